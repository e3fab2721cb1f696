"""The script pythonfmu runs at every fmi2Instantiate of the Miura tube FMU: a thin `Fmi2Slave`.

`build_fmu.py` ships it as ``resources/miura_tube_slave.py``, beside the run-time package
`miura_fmu.runtime` as it is (``resources/miura_fmu/runtime/``, with the package's ``__init__``).
pythonfmu 0.7.0 compiles and executes this script anew for each instance and keeps the class it
finds alive, with its namespace; importing or subclassing a slave class from a packaged module
crashed it (docs/hard-cases.md). So the script holds only this small class, and it delegates by
composition: each instance owns one `EngineSlave` (`miura_fmu.runtime.fmu_engine`, imported once
per process), which forwards every FMI call to the FMU engine in C (the same engine the native FMU
exports); its methods are set on the instance, so the host's calls reach them directly (``do_step``
below is what `Fmi2Slave` requires of a class).

Which `miura_fmu` runs: the one this FMU ships, unless the process has imported a `miura_fmu`
already (a script that also simulates in process); that one is used only if its run-time package
is the very code the FMU was built with (`miura_fmu.runtime.digest`, checked by `EngineSlave`), else
fmi2Instantiate fails with a message that says so.
"""
import importlib.util
import os
import sys
from pathlib import Path

from pythonfmu import Fmi2Slave

# pythonfmu executes this script anew at every fmi2Instantiate and keeps its namespace alive: the
# loading below defines no function and leaves no name behind
if sys.modules.get("miura_fmu") is None:  # load the package shipped beside this script (on sys.path)
    _spec = next((importlib.util.spec_from_file_location("miura_fmu", Path(_d) / "miura_fmu" / "__init__.py",
                                                         submodule_search_locations=[str(Path(_d) / "miura_fmu")])
                  for _d in [*reversed(sys.path), ""] if (Path(_d) / "miura_tube_slave.py").is_file()
                  and (Path(_d) / "miura_fmu" / "runtime").is_dir()), None)
    if _spec is None:
        raise ImportError("the Miura tube FMU's resources (miura_tube_slave.py beside miura_fmu/runtime/) are not on sys.path")
    sys.modules["miura_fmu"] = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(sys.modules["miura_fmu"])
    del _spec

from miura_fmu.runtime import fmu_engine as engine_module  # noqa: E402
from miura_fmu.runtime.params import TubeParameters  # noqa: E402


class MiuraTube(Fmi2Slave):
    author = "miura-fmu"
    description = "Transient deployment dynamics of a Miura-origami tube (Wu, Fang, Chen, Xu)"
    _fmu_state_to_bytes = staticmethod(engine_module.state_to_bytes)
    _fmu_state_from_bytes = staticmethod(engine_module.state_from_bytes)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # while pythonfmu's builder runs this class (MIURA_FMU_BUILDING) there is no engine yet: the FMU's
        # modelDescription is written from the variable table instead (miura_fmu.fmu.model_description)
        if os.environ.get("MIURA_FMU_BUILDING") != "1":
            self._fmi = fmi = engine_module.EngineSlave(self)
            for name in engine_module.FMI_METHODS:
                setattr(self, name, getattr(fmi, name))

    def do_step(self, current_time, step_size):
        return self._fmi.do_step(current_time, step_size)


__all__ = ["MiuraTube", "TubeParameters"]
