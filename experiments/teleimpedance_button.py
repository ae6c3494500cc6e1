"""Tele-impedance button press from muscle-activation states (seed 000, section IV-C, Fig. 10).

``python -m experiments.teleimpedance_button [--quick] [--out DIR] [--seed N] [--trials N]
[--jobs N] [--no-figures]``

The study lives in the package :mod:`experiments.teleimpedance` (robot, operator, conditions,
metrics, study, figures); this module keeps the command and the public names importable from
here. Protocol, modelling choices and results: ``docs/teleimpedance.md``. Outputs in ``--out``:
``results.json``, ``table_conditions.csv``, ``table_trials.csv``, ``table_paired.csv`` and
figures.
"""

from __future__ import annotations

import sys

from experiments.teleimpedance import *  # noqa: F403 - the study's public names, as before
from experiments.teleimpedance import __all__  # noqa: F401
from experiments.teleimpedance.study import main

if __name__ == "__main__":
    sys.exit(main())
