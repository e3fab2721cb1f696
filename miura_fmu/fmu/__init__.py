"""The FMI 2.0 co-simulation FMU: the engine pythonfmu's slave delegates to (`slave`), the script
pythonfmu executes per instance (`script`), the builder behind `build_fmu.py` (`builder`) and the
status shim compiled in front of pythonfmu's library (`shim.c`)."""
