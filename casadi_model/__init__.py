"""The symbolic model of the Miura-ori tube and its code generation, nothing else (imports casadi).

kinematics (Eq. 1-5), energy (Eq. 8-17), damping (S1-S5), effects/ (one module per effect),
lagrangian (the equations of motion by AD), stability, derived (the start state and the outputs
measured from it), layout (meta.json's list of outputs and their dependencies), codegen (C
generation and the content-hash cache of libraries), separate (the functions compiled into libraries of their own
and bound on first use: the Jacobian, the four-lane right-hand side; codegen registers their builders with the
runtime), lanes (four evaluations at once), compile (compile commands in parallel, the objects of generated units
cached by content).

It imports from the rest of the project only the casadi-free declarations, the parameter object
and the variable tables of `miura_fmu.runtime` (and the library loader's hook for what it builds apart), and
compiles ``miura_fmu/runtime/csrc/miura_solvers.c`` into every model library: never the rest of
`miura_fmu`, which sits above it.
"""
