"""The script pythonfmu runs at every fmi2Instantiate of the Miura tube FMU: a thin `Fmi2Slave`.

`build_fmu.py` ships it as ``resources/miura_tube_slave.py``. pythonfmu 0.7.0 compiles and executes
this script anew for each instance and keeps the class it finds alive, with its namespace; importing
or subclassing a slave class from a packaged module crashed it (docs/hard-cases.md). So the script
holds only this small class, and it delegates by composition: each instance owns one
`MiuraTubeEngine` (`miura_fmu.fmu.slave`, shipped as ``miura_fmu_rt/slave.py``, a module imported
once per process), whose `Fmi2Adapter` (the generic FMI 2.0 part, ``miura_fmu_rt/fmi2.py``) serves
the FMI calls: its methods are set on the instance, so the host's calls reach them directly
(``do_step`` below is what `Fmi2Slave` requires of a class).
"""
from pathlib import Path

from pythonfmu import Fmi2Slave

try:  # inside the FMU: the copies shipped in resources/
    from miura_fmu_rt import slave as engine_module
    from miura_fmu_rt.params import TubeParameters
except ImportError:  # in the repository (build time)
    from casadi_model.params import TubeParameters
    from miura_fmu.fmu import slave as engine_module


class MiuraTube(Fmi2Slave):
    author = engine_module.AUTHOR
    description = engine_module.DESCRIPTION
    _fmu_state_to_bytes = staticmethod(engine_module.state_to_bytes)
    _fmu_state_from_bytes = staticmethod(engine_module.state_from_bytes)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        folder = None if self.resources else Path(__file__).resolve().parent
        self._fmi = fmi = engine_module.MiuraTubeEngine(self, folder).fmi
        for name in engine_module.FMI_METHODS:
            setattr(self, name, getattr(fmi, name))

    def do_step(self, current_time, step_size):
        return self._fmi.do_step(current_time, step_size)


__all__ = ["MiuraTube", "TubeParameters"]
