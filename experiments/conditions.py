"""The study of the paper's section III (the button and the box), end to end, for one task.

``python -m experiments.button_press`` / ``python -m experiments.box_push`` (their
:func:`main_for`). The study lives in the package :mod:`experiments.paper` (config, metrics,
trials, study, outputs), whose docstring lists the steps and the conditions; this module keeps
the public names importable from here (and the worker entry points that
:mod:`experiments.cells`, :mod:`experiments.sweep` and the benchmarks use).
"""

from __future__ import annotations

from experiments.paper import *  # noqa: F403 - the study's public names, as before
from experiments.paper import __all__  # noqa: F401
from experiments.paper.config import _log  # noqa: F401 - the entry points the others use
from experiments.paper.trials import (  # noqa: F401
    _WORKER,
    _init_worker,
    _jobs_for_seed,
    _run_job,
    _run_jobs,
)
