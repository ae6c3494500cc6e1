"""Exceptions and warnings shared by every layer (bottom layer: imports nothing from hsmmgmr)."""

from __future__ import annotations

__all__ = ["ConvergenceWarning", "DataWarning", "NotFittedError"]


class NotFittedError(ValueError, RuntimeError):
    """An estimator was used before ``fit`` (or ``load``). A ``ValueError`` (what the models
    raised before) and a ``RuntimeError`` (what :class:`hsmmgmr.skill.Skill` raised), so code
    that caught either keeps working; the message says which method to call."""


class ConvergenceWarning(UserWarning):
    """EM stopped at its iteration limit before the relative change of the total
    log-likelihood fell below ``tol`` (as scikit-learn's ``ConvergenceWarning``): raise
    ``n_iter`` or loosen ``tol``, and check ``converged_`` / ``n_iter_`` on the estimator."""


class DataWarning(UserWarning):
    """A data file reads without error but a value looks like a unit mistake (time in ms,
    angles in degrees, ...). The message names the file and the column and says what to check;
    turn it into an error with ``warnings.simplefilter("error", DataWarning)``."""
