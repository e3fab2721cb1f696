"""Studies over many runs: parameter sweeps (`sweep`, local or on Dask), the paper's Figs. 7-12
(`paper`) and the damping design command (`design_cli`)."""
