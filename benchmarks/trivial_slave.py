"""A trivial pythonfmu slave: two outputs, do_step sets one. Built as an FMU it is the floor of any
pythonfmu FMU (the cost of fmi2DoStep + fmi2GetReal and of an instantiate / free cycle with no model
behind it): benchmarks/fmu_overhead.py and the FMU tests build it from this file."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Trivial(Fmi2Slave):
    """Two outputs; do_step sets one."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a = 0.0
        self.b = 0.0
        self.register_variable(Real("a", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))
        self.register_variable(Real("b", causality=Fmi2Causality.output, variability=Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        self.a = current_time + step_size
        return True
