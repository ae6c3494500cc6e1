"""What every EM loop of the package shares: the convergence rule, progress, the warning.

Convergence rule (HSMM and GMM alike): EM has converged when the relative change of the total
log-likelihood between two iterations is at most ``tol``,
``|L_n - L_{n-1}| <= tol |L_{n-1}|`` (:func:`converged`). A rule on the relative change does not
depend on the number of samples or the units of the data; the GMM records the mean per-sample
log-likelihood, whose relative change is the same number.

Progress (``verbose=True``): a tqdm bar on stderr with the iteration, the log-likelihood and the
relative change when stderr is a terminal, otherwise one summary line per model when EM ends
(a log file gets one line, not a bar redrawn a hundred times). ``progress`` picks the display:
``"auto"`` (the rule above), ``"bar"``, ``"line"``, or a callable that receives the summary line
(a command line routes it through its own printer). Silent unless ``verbose``.

An EM that stops at ``n_iter`` without converging warns
:class:`hsmmgmr.exceptions.ConvergenceWarning` (as scikit-learn does).
"""

from __future__ import annotations

import math
import sys
import warnings
from collections.abc import Callable
from typing import Any

from tqdm import tqdm

from hsmmgmr._validate import positive_int
from hsmmgmr.exceptions import ConvergenceWarning

__all__ = [
    "EMMonitor",
    "Progress",
    "check_n_iter_tol",
    "check_progress",
    "converged",
    "relative_change",
]

Progress = str | Callable[[str], Any]
_MODES = ("auto", "bar", "line")


def relative_change(previous: float, current: float) -> float:
    """``|current - previous| / |previous|`` (0 when equal, inf when ``previous`` is 0)."""
    if current == previous:
        return 0.0
    return abs(current - previous) / abs(previous) if previous != 0.0 else math.inf


def converged(history: list[float], tol: float) -> bool:
    """Whether the last two log-likelihoods of ``history`` differ by at most ``tol`` relatively."""
    return len(history) > 1 and abs(history[-1] - history[-2]) <= tol * abs(history[-2])


def check_n_iter_tol(n_iter: int, tol: float) -> tuple[int, float]:
    """``(n_iter, tol)`` as (int >= 1, finite float >= 0); ValueError naming the bad one."""
    n_iter = positive_int(n_iter, "n_iter")
    try:
        t = float(tol)
    except (TypeError, ValueError):
        t = math.nan
    if not (math.isfinite(t) and t >= 0):
        raise ValueError(f"tol must be finite and >= 0, got {tol!r}")
    return n_iter, t


def check_progress(progress: Progress) -> Progress:
    """``progress`` unchanged if it is ``"auto"``, ``"bar"``, ``"line"`` or a callable."""
    if callable(progress) or progress in _MODES:
        return progress
    raise ValueError(
        f"progress must be 'auto', 'bar', 'line' or a callable taking one line, got {progress!r}"
    )


def _stderr_is_terminal() -> bool:
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


class EMMonitor:
    """Records one EM run: log-likelihood history, convergence, progress display, warning.

    Parameters
    ----------
    name : what is trained, e.g. ``"HSMM K=15"`` (starts the progress line and the warning).
    n_iter, tol : the iteration limit and the relative tolerance of :func:`converged`.
    verbose : show progress at all.
    progress : how (module docstring).
    """

    def __init__(
        self, name: str, n_iter: int, tol: float, verbose: bool, progress: Progress = "auto"
    ) -> None:
        self.name = name
        self.n_iter = int(n_iter)
        self.tol = float(tol)
        self.history: list[float] = []
        self._sink: Callable[[str], Any] | None = None
        self._bar = None
        if not verbose:
            return
        progress = check_progress(progress)
        if callable(progress):
            self._sink = progress
        elif progress == "bar" or (progress == "auto" and _stderr_is_terminal()):
            self._bar = tqdm(total=self.n_iter, desc=name, unit="iter", file=sys.stderr)
        else:
            self._sink = lambda line: print(line, file=sys.stderr, flush=True)

    @property
    def last_change(self) -> float:
        """Relative change of the last iteration (nan before the second one)."""
        h = self.history
        return relative_change(h[-2], h[-1]) if len(h) > 1 else math.nan

    def record(self, log_likelihood: float) -> bool:
        """Append one iteration's log-likelihood; returns whether EM has now converged."""
        self.history.append(float(log_likelihood))
        if self._bar is not None:
            self._bar.update(1)
            self._bar.set_postfix(loglik=f"{log_likelihood:.6g}", rel=f"{self.last_change:.2e}")
        return converged(self.history, self.tol)

    def finish(self, is_converged: bool, stacklevel: int = 3) -> None:
        """Close the display, write the summary line, warn if EM did not converge."""
        n = len(self.history)
        ll = self.history[-1] if self.history else math.nan
        if self._bar is not None:
            self._bar.close()
        if self._sink is not None:
            state = "converged" if is_converged else "NOT converged"
            self._sink(
                f"{self.name}: {n} EM iterations, log-likelihood {ll:.6g}, relative change "
                f"{self.last_change:.2e} ({state}, tol={self.tol:g})"
            )
        if not is_converged:
            change = (
                f"the relative change of the log-likelihood was {self.last_change:.2e} at the "
                "last iteration"
                if n > 1
                else "a single iteration measures no change"
            )
            warnings.warn(
                f"{self.name}: EM stopped after {n} iterations (n_iter={self.n_iter}) without "
                f"converging ({change}, tol={self.tol:g}). Increase n_iter or tol, or check "
                "the data (too few or degenerate demonstrations, too many states); "
                "converged_ and n_iter_ record the outcome.",
                ConvergenceWarning,
                stacklevel=stacklevel,
            )
