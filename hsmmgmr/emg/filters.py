"""sEMG filters: one import place for the envelope machinery, which lives in four modules.

- :mod:`hsmmgmr.emg.design`: filter design (Butterworth sections, Savitzky-Golay taps, the
  activation filter's transfer function, seed 003's windows);
- :mod:`hsmmgmr.emg.streaming`: streaming filters (:class:`CausalLTI`, :class:`CausalFIR`,
  :class:`MovingMax`);
- :mod:`hsmmgmr.emg.envelopes` and :mod:`hsmmgmr.emg.envelope_options`: :class:`Envelope`,
  :func:`envelope` and the typed settings of each kind;
- :mod:`hsmmgmr.emg.activation`: seed 002's activation filter and its fit to a force.

Every name below is importable from here as before (``from hsmmgmr.emg.filters import
Envelope``); new code may import from the module that defines it.
"""

from hsmmgmr.emg.activation import (
    ActivationFilterParams,
    activation_filter,
    default_activation_params,
    fit_activation_filter,
)
from hsmmgmr.emg.design import (
    SEED003_FS,
    SEED003_MOVMAX,
    SEED003_SAVGOL,
    activation_filter_coeffs,
    butter_sos,
    check_cutoff,
    savgol_causal_coeffs,
    savgol_taps,
    seed003_window,
)
from hsmmgmr.emg.envelope_options import (
    KINDS,
    ActivationOptions,
    EnvelopeOptions,
    MovmaxSavgolOptions,
    PaperOptions,
    RectifyLowpassOptions,
    make_options,
)
from hsmmgmr.emg.envelopes import Envelope, envelope, fit_normalisation
from hsmmgmr.emg.streaming import CausalFIR, CausalLTI, MovingMax

__all__ = [
    "KINDS",
    "SEED003_FS",
    "SEED003_MOVMAX",
    "SEED003_SAVGOL",
    "ActivationFilterParams",
    "ActivationOptions",
    "CausalFIR",
    "CausalLTI",
    "Envelope",
    "EnvelopeOptions",
    "MovingMax",
    "MovmaxSavgolOptions",
    "PaperOptions",
    "RectifyLowpassOptions",
    "activation_filter",
    "activation_filter_coeffs",
    "butter_sos",
    "check_cutoff",
    "default_activation_params",
    "envelope",
    "fit_activation_filter",
    "fit_normalisation",
    "make_options",
    "savgol_causal_coeffs",
    "savgol_taps",
    "seed003_window",
]
