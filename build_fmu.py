#!/usr/bin/env python3
"""Build the Miura tube FMI 2.0 co-simulation FMU, or an SSP system of it on a spacecraft bus.

    python3 build_fmu.py [--scene paper-nominal] [--set NAME=VALUE ...] [-o FILE.fmu]
    python3 build_fmu.py --ssp boom-on-spacecraft [--set NAME=VALUE ...] [--step-size H] [-o DIR]

The same command as `miura build-fmu` (its options and exit codes: `miura_fmu/fmu/cli.py`).
"""
from __future__ import annotations

import sys

from miura_fmu.fmu.cli import main

if __name__ == "__main__":
    sys.exit(main())
