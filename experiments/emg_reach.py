"""Continuous 3-D reach and grasp from a trained sEMG velocity decoder (seed 003), simulated.

``python -m experiments.emg_reach --help``; docs/emg_reach.md has the protocol and results.

The study lives in the package :mod:`experiments.reach` (config, user, features, training,
assessment, study, figures); this module keeps the command and the public names importable
from here (and the worker entry points ``_init_worker`` / ``run_task`` the benchmark uses).
"""

from __future__ import annotations

import sys

from experiments.reach import *  # noqa: F403 - the study's public names, as before
from experiments.reach import (  # noqa: F401 - __all__ and the benchmark's worker entry points
    __all__,
    _init_worker,
    _Robot,
)
from experiments.reach.study import main

if __name__ == "__main__":
    sys.exit(main())
