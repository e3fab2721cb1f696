"""Studies over many runs: parameter sweeps (`sweep`, its points `sweep_points`, its command
`sweep_cli`; local or on Dask), the paper's Figs. 7-12 (`paper`, drawn by `paper_figures`) and the
damping design command (`design_cli`)."""
