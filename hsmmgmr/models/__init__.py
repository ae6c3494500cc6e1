"""Models: explicit-duration HSMM (+ online filter, GMR), GMM baseline, Gaussian conditioning,
sEMG velocity decoders (seed 003), the GPOMDP learner (seed 002, ``gpomdp``) and the task-error
RLS beside it (``task_error``)."""

from hsmmgmr.exceptions import ConvergenceWarning, NotFittedError
from hsmmgmr.models._ffi import get_num_threads, set_num_threads
from hsmmgmr.models._viterbi import Segmentation
from hsmmgmr.models.decoder import LinearDecoder, MLPDecoder
from hsmmgmr.models.gmm import GMM
from hsmmgmr.models.hsmm import HSMM
from hsmmgmr.models.online import (
    FilterLostError,
    HSMMFilter,
    OnlineRegressor,
    OnlineRegressorGroup,
)
from hsmmgmr.models.params import HSMMParams
from hsmmgmr.models.tracking import OnlineTracker

__all__ = [
    "HSMM",
    "ConvergenceWarning",
    "FilterLostError",
    "HSMMParams",
    "HSMMFilter",
    "NotFittedError",
    "OnlineRegressor",
    "OnlineRegressorGroup",
    "OnlineTracker",
    "GMM",
    "LinearDecoder",
    "MLPDecoder",
    "Segmentation",
    "get_num_threads",
    "set_num_threads",
]
