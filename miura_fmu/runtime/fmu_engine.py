"""The pythonfmu FMU's side of the FMU engine: every FMI call forwarded to the engine in C, through ctypes.

The Miura tube's FMI rules (the state machine, typed get/set with their checks, continuous stepping,
events, the FMU state) are the FMU engine's (the FMI layer ``miura_fmu/fmu/engine/fmi2_layer.c`` over
the tube model ``tube_model.c``), compiled with the model into ``resources/model/libmiura_fmu.so``: the
same fmi2 functions the native FMU exports, loaded here privately (ctypes, RTLD_LOCAL). This module
holds no rule of its own. Each `EngineSlave` owns one engine instance; pythonfmu's callbacks
(``setup_experiment``, ``do_step``, ``get_real``, ...) become one foreign call each, and the status each returns reaches the host through the FMU's status shim
(``miura_fmu/fmu/shim.c``: ``miura_shim_status``), whose logger (``miura_shim_logger``) the engine
logs to (errors, and events under logEvents as the master switched it). FMU states are the engine's
serialized bytes (its GUID and checksum inside), which pythonfmu keeps and hands back.

Standard library only (ctypes): the FMU needs no numpy for this.
"""
from __future__ import annotations

import ctypes as C
import json
from pathlib import Path

from . import digest

CONFIG_NAME = "miura_fmu.json"
ENGINE_LIBRARY = "libmiura_fmu.so"
_int, _vr, _size, _dp = C.c_int, C.c_uint, C.c_size_t, C.c_double
#: the callbacks pythonfmu makes on a slave instance: the script's class routes them to its engine
FMI_METHODS = ("setup_experiment", "enter_initialization_mode", "exit_initialization_mode", "do_step", "terminate",
               "get_real", "get_integer", "get_boolean", "get_string", "set_real", "set_integer", "set_boolean",
               "set_string", "_get_fmu_state", "_set_fmu_state")


class _Callbacks(C.Structure):
    _fields_ = [("logger", C.c_void_p), ("allocateMemory", C.c_void_p), ("freeMemory", C.c_void_p),
                ("stepFinished", C.c_void_p), ("componentEnvironment", C.c_void_p)]


_LIBS: dict[str, tuple] = {}


def _load(resources: Path, identifier: str):
    """(engine library, status shim) of the FMU whose resources are `resources`, loaded once per process."""
    key = str(resources)
    if key not in _LIBS:
        lib = C.CDLL(str(resources / "model" / ENGINE_LIBRARY))
        shim = C.CDLL(str(resources.parent / "binaries" / "linux64" / f"{identifier}.so"))
        shim.miura_shim_status.argtypes = [_int]
        shim.miura_shim_log.argtypes = [_int, C.c_char_p, C.c_char_p]
        comp = C.c_void_p
        lib.fmi2Instantiate.restype = comp
        lib.fmi2Instantiate.argtypes = [C.c_char_p, _int, C.c_char_p, C.c_char_p, C.POINTER(_Callbacks), _int, _int]
        lib.fmi2FreeInstance.argtypes = [comp]
        for name, args in (("SetupExperiment", [comp, _int, _dp, _dp, _int, _dp]), ("EnterInitializationMode", [comp]),
                           ("ExitInitializationMode", [comp]), ("Terminate", [comp]),
                           ("DoStep", [comp, _dp, _dp, _int]),
                           ("GetReal", [comp, C.c_void_p, _size, C.c_void_p]), ("SetReal", [comp, C.c_void_p, _size, C.c_void_p]),
                           ("GetInteger", [comp, C.c_void_p, _size, C.c_void_p]),
                           ("SetInteger", [comp, C.c_void_p, _size, C.c_void_p]),
                           ("GetBoolean", [comp, C.c_void_p, _size, C.c_void_p]),
                           ("SetBoolean", [comp, C.c_void_p, _size, C.c_void_p]),
                           ("GetString", [comp, C.c_void_p, _size, C.c_void_p]),
                           ("SetString", [comp, C.c_void_p, _size, C.c_void_p]),
                           ("GetFMUstate", [comp, C.POINTER(C.c_void_p)]), ("SetFMUstate", [comp, C.c_void_p]),
                           ("FreeFMUstate", [comp, C.POINTER(C.c_void_p)]),
                           ("SerializedFMUstateSize", [comp, C.c_void_p, C.POINTER(_size)]),
                           ("SerializeFMUstate", [comp, C.c_void_p, C.c_char_p, _size]),
                           ("DeSerializeFMUstate", [comp, C.c_char_p, _size, C.POINTER(C.c_void_p)])):
            f = getattr(lib, f"fmi2{name}")
            f.argtypes, f.restype = args, _int
        _LIBS[key] = (lib, shim)
    return _LIBS[key]


class EngineSlave:
    """One FMU instance: an engine instance, and pythonfmu's callbacks as calls of it. `slave` is the
    pythonfmu `Fmi2Slave` of the FMU's script (its resources and instance name)."""

    def __init__(self, slave):
        self._c = None
        res = Path(slave.resources)
        cfg = json.loads((res / CONFIG_NAME).read_text())
        lib, shim = _load(res, slave.modelName)
        self._lib, self._shim = lib, shim
        if cfg.get("runtime_digest") != (here := digest()):
            self._refuse(f"this process runs miura_fmu.runtime from {Path(__file__).parent} (code {here}), but the FMU was "
                         f"built with other code ({cfg.get('runtime_digest')}): it uses the run time it ships unless the "
                         "process imported miura_fmu before; load it in a process without miura_fmu, or rebuild the FMU "
                         "with the miura_fmu this process has")
        # the engine logs through the shim, which knows the host's logger and what the master switched on
        self._cb = _Callbacks(C.cast(shim.miura_shim_logger, C.c_void_p), None, None, None, None)
        guid = cfg.get("guid")
        if not guid:
            self._refuse(f"{res / CONFIG_NAME} has no GUID: the FMU was not built by miura_fmu.fmu.builder; rebuild it")
        self._c = lib.fmi2Instantiate(slave.instance_name.encode(), 1, guid.encode(), None, C.byref(self._cb), 0, 1)
        if not self._c:
            raise RuntimeError("fmi2Instantiate: the FMU engine refused the instance (see the message before)")
        c = self._c
        self._step = lib.fmi2DoStep
        self._get_real, self._set_real = lib.fmi2GetReal, lib.fmi2SetReal
        self._status = shim.miura_shim_status
        self._arrays: dict = {}
        for name, fn in (("enter_initialization_mode", lib.fmi2EnterInitializationMode),
                         ("exit_initialization_mode", lib.fmi2ExitInitializationMode),
                         ("terminate", lib.fmi2Terminate)):
            setattr(self, name, lambda fn=fn: self._done(fn(c)))
        self.get_integer = self._getter(lib.fmi2GetInteger, C.c_int, int)
        self.get_boolean = self._getter(lib.fmi2GetBoolean, C.c_int, bool)
        self.get_string = self._getter(lib.fmi2GetString, C.c_char_p, lambda b: (b or b"").decode())
        self.set_integer = self._setter(lib.fmi2SetInteger, C.c_int, int)
        self.set_boolean = self._setter(lib.fmi2SetBoolean, C.c_int, int)
        self.set_string = self._setter(lib.fmi2SetString, C.c_char_p, lambda s: str(s).encode())

    def _refuse(self, message: str) -> None:
        self._shim.miura_shim_log(3, b"logStatusError", f"fmi2Instantiate: {message}".replace("%", " percent").encode())
        raise RuntimeError(message)

    def _done(self, st: int) -> None:
        if st:
            self._status(st)

    def __del__(self):
        if getattr(self, "_c", None):
            self._lib.fmi2FreeInstance(self._c)
            self._c = None

    # -- the per-step calls: one foreign call each ---------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._done(self._lib.fmi2SetupExperiment(self._c, tolerance is not None, tolerance or 0.0, start_time,
                                                     stop_time is not None, 0.0 if stop_time is None else stop_time))

    def do_step(self, current_time: float, step_size: float) -> bool:
        st = self._step(self._c, current_time, step_size, 1)
        if st:
            self._status(st)
        return True  # the status reaches the host through the shim

    def _vrs(self, vrs, ctype):
        key = (tuple(vrs), ctype)
        arrays = self._arrays.get(key)
        if arrays is None:
            n = len(key[0])
            arrays = ((_vr * max(n, 1))(*key[0]), (ctype * max(n, 1))(), n)
            if len(self._arrays) < 256:
                self._arrays[key] = arrays
        return arrays

    def get_real(self, vrs):
        refs, out, n = self._vrs(vrs, _dp)
        st = self._get_real(self._c, refs, n, out)
        if st:
            self._status(st)
        return out[:n]

    def set_real(self, vrs, values):
        refs, buf, n = self._vrs(vrs, _dp)  # the value array is get_real's too: each call fills it first
        buf[:n] = values
        st = self._set_real(self._c, refs, n, buf)
        if st:
            self._status(st)

    def _getter(self, fn, ctype, convert):
        def get(vrs):
            n = len(vrs)
            out = (ctype * max(n, 1))()
            self._done(fn(self._c, (_vr * max(n, 1))(*vrs), n, out))
            return [convert(v) for v in out[:n]]
        return get

    def _setter(self, fn, ctype, convert):
        def put(vrs, values):
            n = len(vrs)
            self._done(fn(self._c, (_vr * max(n, 1))(*vrs), n, (ctype * max(n, 1))(*[convert(v) for v in values])))
        return put

    # -- the FMU state: the engine's bytes ------------------------------------------------------------
    def _get_fmu_state(self):
        lib, h = self._lib, C.c_void_p()
        st = lib.fmi2GetFMUstate(self._c, C.byref(h))
        if st:
            self._status(st)
            return b""
        n = _size()
        lib.fmi2SerializedFMUstateSize(self._c, h, C.byref(n))
        buf = C.create_string_buffer(n.value)
        st = lib.fmi2SerializeFMUstate(self._c, h, buf, n.value)
        lib.fmi2FreeFMUstate(self._c, C.byref(h))
        self._done(st)
        return buf.raw

    def _set_fmu_state(self, state):
        lib, h = self._lib, C.c_void_p()
        data = bytes(state)
        st = lib.fmi2DeSerializeFMUstate(self._c, data, len(data), C.byref(h))
        if not st:
            st = lib.fmi2SetFMUstate(self._c, h)
            lib.fmi2FreeFMUstate(self._c, C.byref(h))
        self._done(st)


def state_to_bytes(state) -> bytes:
    """A saved FMU state as bytes (fmi2SerializeFMUstate): the engine's bytes already."""
    return bytes(state)


def state_from_bytes(data: bytes):
    return bytes(data)


__all__ = ["CONFIG_NAME", "ENGINE_LIBRARY", "EngineSlave", "FMI_METHODS", "state_from_bytes", "state_to_bytes"]
