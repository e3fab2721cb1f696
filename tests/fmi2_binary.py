"""Raw FMI 2.0 co-simulation calls on an FMU's binary (ctypes, no wrapper that raises): every fmi2
function, its status as returned, and the messages the FMU logged during each call.

A plain module (not a test): the contract tests' child processes import it too.
"""
from __future__ import annotations

import ctypes as C
from pathlib import Path

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")

_comp, _vr, _size, _real, _int, _str, _state = C.c_void_p, C.c_uint, C.c_size_t, C.c_double, C.c_int, C.c_char_p, C.c_void_p
LOGGER = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p)
ALLOC = C.CFUNCTYPE(C.c_void_p, C.c_size_t, C.c_size_t)
FREE = C.CFUNCTYPE(None, C.c_void_p)
STEP_FINISHED = C.CFUNCTYPE(None, C.c_void_p, C.c_int)


class Callbacks(C.Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOC), ("freeMemory", FREE),
                ("stepFinished", STEP_FINISHED), ("componentEnvironment", C.c_void_p)]


#: name -> (restype, argtypes) of every fmi2 function of a co-simulation FMU
PROTOTYPES = {
    "fmi2GetTypesPlatform": (C.c_char_p, []), "fmi2GetVersion": (C.c_char_p, []),
    "fmi2SetDebugLogging": (_int, [_comp, _int, _size, C.POINTER(_str)]),
    "fmi2Instantiate": (_comp, [_str, _int, _str, _str, C.POINTER(Callbacks), _int, _int]),
    "fmi2FreeInstance": (None, [_comp]),
    "fmi2SetupExperiment": (_int, [_comp, _int, _real, _real, _int, _real]),
    "fmi2EnterInitializationMode": (_int, [_comp]), "fmi2ExitInitializationMode": (_int, [_comp]),
    "fmi2Terminate": (_int, [_comp]), "fmi2Reset": (_int, [_comp]),
    "fmi2GetReal": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_real)]),
    "fmi2GetInteger": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_int)]),
    "fmi2GetBoolean": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_int)]),
    "fmi2GetString": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_str)]),
    "fmi2SetReal": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_real)]),
    "fmi2SetInteger": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_int)]),
    "fmi2SetBoolean": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_int)]),
    "fmi2SetString": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_str)]),
    "fmi2GetFMUstate": (_int, [_comp, C.POINTER(_state)]), "fmi2SetFMUstate": (_int, [_comp, _state]),
    "fmi2FreeFMUstate": (_int, [_comp, C.POINTER(_state)]),
    "fmi2SerializedFMUstateSize": (_int, [_comp, _state, C.POINTER(_size)]),
    "fmi2SerializeFMUstate": (_int, [_comp, _state, C.c_char_p, _size]),
    "fmi2DeSerializeFMUstate": (_int, [_comp, C.c_char_p, _size, C.POINTER(_state)]),
    "fmi2GetDirectionalDerivative": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_vr), _size, C.POINTER(_real),
                                            C.POINTER(_real)]),
    "fmi2SetRealInputDerivatives": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_int), C.POINTER(_real)]),
    "fmi2GetRealOutputDerivatives": (_int, [_comp, C.POINTER(_vr), _size, C.POINTER(_int), C.POINTER(_real)]),
    "fmi2DoStep": (_int, [_comp, _real, _real, _int]), "fmi2CancelStep": (_int, [_comp]),
    "fmi2GetStatus": (_int, [_comp, _int, C.POINTER(_int)]), "fmi2GetRealStatus": (_int, [_comp, _int, C.POINTER(_real)]),
    "fmi2GetIntegerStatus": (_int, [_comp, _int, C.POINTER(_int)]),
    "fmi2GetBooleanStatus": (_int, [_comp, _int, C.POINTER(_int)]),
    "fmi2GetStringStatus": (_int, [_comp, _int, C.POINTER(_str)]),
}


class Binary:
    """The fmi2 functions of one FMU binary (an unpacked FMU folder and its model identifier)."""

    def __init__(self, folder: str | Path, identifier: str, platform: str = "linux64"):
        self.folder = Path(folder)
        self.lib = C.CDLL(str(self.folder / "binaries" / platform / f"{identifier}.so"))
        self.f = {}
        for name, (res, args) in PROTOTYPES.items():
            fn = getattr(self.lib, name)
            fn.restype, fn.argtypes = res, args
            self.f[name] = fn
        self.resources = (self.folder / "resources").as_uri()


class Instance:
    """One instance: every call returns its status (and what it gets); `messages` holds what the FMU
    logged, (status, category, message), cleared by `take_messages`."""

    def __init__(self, binary: Binary, guid: str, name: str = "instance", logging_on: bool = False):
        self.b, self.f = binary, binary.f
        self.messages: list[tuple[int, str, str]] = []

        def logger(env, instance, status, category, message):
            self.messages.append((status, (category or b"").decode(errors="replace"), (message or b"").decode(errors="replace")))

        libc = C.CDLL(None)
        self._keep = [LOGGER(logger), ALLOC(C.cast(libc.calloc, C.c_void_p).value), FREE(C.cast(libc.free, C.c_void_p).value),
                      STEP_FINISHED(lambda env, status: None)]
        self.callbacks = Callbacks(*self._keep, None)
        self.c = self.f["fmi2Instantiate"](name.encode(), 1, guid.encode(), binary.resources.encode(),
                                           C.byref(self.callbacks), 0, int(logging_on))

    def take_messages(self) -> list[tuple[int, str, str]]:
        m, self.messages = self.messages, []
        return m

    # -- calls, each returning (status, result) -------------------------------------------------
    def call(self, name: str, *args):
        return self.f[name](self.c, *args)

    def get(self, kind: str, vrs: list[int], n: int | None = None):
        ctype = {"Real": _real, "Integer": _int, "Boolean": _int, "String": _str}[kind]
        n = len(vrs) if n is None else n
        out = (ctype * max(n, len(vrs), 1))()
        st = self.call(f"fmi2Get{kind}", (_vr * max(len(vrs), 1))(*vrs), n, out)
        return st, list(out[:len(vrs)])

    def set(self, kind: str, vrs: list[int], values: list, n: int | None = None):
        ctype = {"Real": _real, "Integer": _int, "Boolean": _int, "String": _str}[kind]
        n = len(vrs) if n is None else n
        vals = [v.encode() if isinstance(v, str) else v for v in values]
        return self.call(f"fmi2Set{kind}", (_vr * max(len(vrs), 1))(*vrs), n, (ctype * max(len(vals), 1))(*vals))

    def get_state(self, into: int | None = None):
        p = _state(into)
        st = self.call("fmi2GetFMUstate", C.byref(p))
        return st, p.value

    def free_state(self, handle):
        p = _state(handle)
        st = self.call("fmi2FreeFMUstate", C.byref(p))
        return st, p.value

    def serialize(self, handle):
        n = _size(0)
        st = self.call("fmi2SerializedFMUstateSize", _state(handle), C.byref(n))
        if st > WARNING:
            return st, None
        buf = C.create_string_buffer(n.value)
        st = self.call("fmi2SerializeFMUstate", _state(handle), buf, n.value)
        return st, buf.raw if st <= WARNING else None

    def deserialize(self, data: bytes):
        p = _state(None)
        st = self.call("fmi2DeSerializeFMUstate", data, len(data), C.byref(p))
        return st, p.value

    def free(self) -> None:
        if self.c:
            self.f["fmi2FreeInstance"](self.c)
            self.c = None


__all__ = ["Binary", "Instance", "OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING", "STATUS_NAMES"]
