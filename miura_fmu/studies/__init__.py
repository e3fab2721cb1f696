"""Studies over many runs: parameter sweeps (`sweep`, its points `sweep_points`, its command
`sweep_cli`; local or on Dask), the paper's Figs. 7-12 (`paper`, drawn by `paper_figures`) and the
damping design (`design/`, with its command ``miura optimize-damping``).

The top layer: a study may import anything below it (`casadi_model`, `miura_fmu.runtime`, the
scenes, simulate, tables, plots); nothing below imports a study.
"""
