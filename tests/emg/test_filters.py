"""Tests of hsmmgmr.emg.filters against closed forms, brute-force loops and scipy references."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from hsmmgmr.emg import Envelope, envelope
from hsmmgmr.emg.envelope_options import (
    ActivationOptions,
    MovmaxSavgolOptions,
    PaperOptions,
    RectifyLowpassOptions,
    make_options,
)
from hsmmgmr.emg.filters import (
    KINDS,
    ActivationFilterParams,
    CausalFIR,
    CausalLTI,
    activation_filter,
    activation_filter_coeffs,
    butter_sos,
    default_activation_params,
    fit_activation_filter,
    fit_normalisation,
    savgol_causal_coeffs,
    savgol_taps,
    seed003_window,
)

RNG = np.random.default_rng(12345)
X_LONG = RNG.normal(size=(3000, 3))


def _chunked(env: Envelope, x: np.ndarray, sizes: list[int]) -> np.ndarray:
    out, i = [], 0
    for n in sizes:
        out.append(env.process(x[i : i + n]))
        i += n
    out.append(env.process(x[i:]))
    return np.concatenate(out, axis=0)


# --------------------------------------------------------------------------------------------
# streaming == whole signal
# --------------------------------------------------------------------------------------------
@settings(max_examples=12, deadline=None)
@given(
    kind=st.sampled_from(KINDS),
    sizes=st.lists(st.integers(min_value=0, max_value=400), min_size=1, max_size=25),
)
def test_chunked_equals_whole(kind: str, sizes: list[int]) -> None:
    fs = 1000.0
    whole = envelope(X_LONG, fs, kind=kind)
    chunked = _chunked(Envelope(kind, fs), X_LONG, sizes)
    assert chunked.shape == whole.shape
    np.testing.assert_allclose(chunked, whole, rtol=0, atol=1e-12)


def test_sample_by_sample_equals_whole_at_200hz() -> None:
    x = X_LONG[:600]
    for kind in KINDS:
        env = Envelope(kind, 200.0)
        one = np.concatenate([env.process(x[i : i + 1]) for i in range(x.shape[0])])
        np.testing.assert_allclose(one, envelope(x, 200.0, kind=kind), rtol=0, atol=1e-12)


def test_reset_restarts_from_rest() -> None:
    env = Envelope("paper", 500.0)
    first = env.process(X_LONG[:700])
    env.process(X_LONG[700:900])
    env.reset()
    np.testing.assert_array_equal(env.process(X_LONG[:700]), first)


# --------------------------------------------------------------------------------------------
# "paper" against an independent composition of the stages
# --------------------------------------------------------------------------------------------
def _butter2_lowpass_closed_form(fc: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear-transformed 2nd-order Butterworth low-pass (prewarped), textbook formulas."""
    k = np.tan(np.pi * fc / fs)
    norm = 1.0 / (1.0 + np.sqrt(2.0) * k + k * k)
    b = np.array([k * k, 2 * k * k, k * k]) * norm
    a = np.array([1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - np.sqrt(2.0) * k + k * k) * norm])
    return b, a


def _butter2_highpass_closed_form(fc: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    k = np.tan(np.pi * fc / fs)
    norm = 1.0 / (1.0 + np.sqrt(2.0) * k + k * k)
    b = np.array([1.0, -2.0, 1.0]) * norm
    a = np.array([1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - np.sqrt(2.0) * k + k * k) * norm])
    return b, a


@pytest.mark.parametrize("fs", [200.0, 1000.0, 2048.0])
def test_butter_sos_matches_closed_form(fs: float) -> None:
    b, a = scipy.signal.sos2tf(butter_sos(2.5, fs, 2))
    bc, ac = _butter2_lowpass_closed_form(2.5, fs)
    np.testing.assert_allclose(b, bc, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(a, ac, rtol=1e-9)
    # -3 dB at the cut-off, unit DC gain
    _, h = scipy.signal.sosfreqz(butter_sos(2.5, fs, 2), worN=[0.0, 2.5], fs=fs)
    np.testing.assert_allclose(np.abs(h), [1.0, 1.0 / np.sqrt(2.0)], rtol=1e-9)


def test_paper_envelope_equals_loop_reference() -> None:
    fs, n = 1000.0, 50
    x = X_LONG[:1500, :2]
    bh, ah = _butter2_highpass_closed_form(20.0, fs)
    bl, al = _butter2_lowpass_closed_form(2.5, fs)

    def iir(b: np.ndarray, a: np.ndarray, u: np.ndarray) -> np.ndarray:
        y = np.zeros_like(u)
        for t in range(u.size):
            acc = sum(b[k] * u[t - k] for k in range(3) if t - k >= 0)
            acc -= sum(a[k] * y[t - k] for k in (1, 2) if t - k >= 0)
            y[t] = acc
        return y

    ref = np.empty_like(x)
    for c in range(x.shape[1]):
        r = np.abs(iir(bh, ah, x[:, c]))
        ma = np.array([r[max(0, t - n + 1) : t + 1].sum() / n for t in range(r.size)])
        ref[:, c] = iir(bl, al, ma)
    got = envelope(x, fs, kind="paper", ma_window_s=n / fs)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_rectify_lowpass_without_highpass_is_abs_then_butter() -> None:
    fs = 500.0
    x = X_LONG[:800] + 3.0  # DC offset kept on purpose: no high-pass here
    got = envelope(x, fs, kind="rectify_lowpass", highpass_hz=None)
    b, a = _butter2_lowpass_closed_form(3.6, fs)
    ref = scipy.signal.lfilter(b, a, np.abs(x), axis=0)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_one_dimensional_input_gives_one_dimensional_output() -> None:
    y = envelope(X_LONG[:300, 0], 200.0)
    assert y.shape == (300,)
    np.testing.assert_array_equal(y, envelope(X_LONG[:300, :1], 200.0)[:, 0])


# --------------------------------------------------------------------------------------------
# lag: causal vs zero-phase on an amplitude-modulated carrier
# --------------------------------------------------------------------------------------------
def _best_lag(y: np.ndarray, ref: np.ndarray, fs: float, max_lag_s: float = 0.4) -> float:
    """Lag (s) maximising corr(y(t + lag), ref(t)); positive = y lags behind ref."""
    skip = int(2 * fs)
    lags = np.arange(-int(max_lag_s * fs), int(max_lag_s * fs) + 1)
    rr = ref[skip:-skip]
    n = rr.size
    cc = [np.corrcoef(y[skip + lag : skip + lag + n], rr)[0, 1] for lag in lags]
    return lags[int(np.argmax(cc))] / fs


@pytest.mark.parametrize("fs", [200.0, 1000.0, 2048.0])
@pytest.mark.parametrize("kind", ["paper", "rectify_lowpass"])
def test_causal_lag_equals_group_delay_and_offline_has_none(fs: float, kind: str) -> None:
    # Deterministic AM signal: a slowly varying amplitude m(t) on a carrier at the Nyquist
    # rate, (-1)^n, which the 20 Hz high-pass passes with unit gain, so |x| = m exactly and the
    # envelope is the smoothing chain applied to m: its lag is the chain's DC group delay.
    rng = np.random.default_rng(0)
    t_len = int(60 * fs)
    sm = scipy.signal.sosfiltfilt(butter_sos(0.3, fs, 4), rng.standard_normal(t_len))
    mod = 0.1 + 0.9 * (sm - sm.min()) / (sm.max() - sm.min())
    x = (mod * (-1.0) ** np.arange(t_len))[:, None]
    # moving average: (N - 1) / 2 samples; 2nd-order Butterworth: sqrt(2) / omega_c.
    expected = np.sqrt(2.0) / (2 * np.pi * (2.5 if kind == "paper" else 3.6))
    if kind == "paper":
        expected += (round(0.05 * fs) - 1) / 2 / fs
    causal = envelope(x, fs, kind)[:, 0]
    offline = envelope(x, fs, kind, causal=False)[:, 0]
    assert abs(_best_lag(causal, mod, fs) - expected) <= 1.5 / fs + 0.002
    assert _best_lag(offline, mod, fs) == 0.0


# --------------------------------------------------------------------------------------------
# Savitzky-Golay and moving max (seed 003)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("window", "degree"), [(7, 2), (31, 5), (100, 5), (500, 5), (1000, 5)])
def test_savgol_causal_taps_equal_polyfit_at_last_point(window: int, degree: int) -> None:
    rng = np.random.default_rng(window)
    seg = rng.normal(size=window)
    t = np.arange(window) / window  # abscissa scale does not change the fitted value
    coef = np.polynomial.polynomial.polyfit(t, seg, degree)
    ref = np.polynomial.polynomial.polyval(t[-1], coef)
    taps = savgol_causal_coeffs(window, degree)
    assert taps.shape == (window,)
    assert taps @ seg[::-1] == pytest.approx(ref, rel=1e-8, abs=1e-10)
    assert taps.sum() == pytest.approx(1.0, abs=1e-10)


def test_savgol_taps_match_scipy_where_scipy_is_accurate() -> None:
    for pos in (0, 5, 10):
        np.testing.assert_allclose(
            savgol_taps(11, 3, pos),
            scipy.signal.savgol_coeffs(11, 3, pos=pos, use="dot"),
            atol=1e-12,
        )


@pytest.mark.xfail(
    strict=True,
    reason=(
        "scipy.signal.savgol_coeffs is inaccurate for long windows (scipy/scipy#20825; scipy "
        "1.17.1: taps of (500, 5, pos=499) sum to 0.0012). If this XPASSes, scipy is fixed: "
        "replace hsmmgmr.emg.design.savgol_taps by savgol_coeffs(..., use='dot') and drop this "
        "test"
    ),
)
def test_scipy_savgol_coeffs_long_window_is_fixed_upstream() -> None:
    # The filter's own taps (500 samples, degree 5, at the newest sample) sum to 1 like any
    # Savitzky-Golay taps: a constant passes unchanged. scipy's must do the same once fixed,
    # and agree with ours.
    taps = scipy.signal.savgol_coeffs(500, 5, pos=499, use="dot")
    assert taps.sum() == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(taps, savgol_taps(500, 5, 499), rtol=0, atol=1e-9)


@pytest.mark.parametrize("odd", [False, True])
def test_movmax_savgol_equals_loop_reference(odd: bool) -> None:
    fs = 200.0
    x = X_LONG[:400, :2] * 3.0 + 0.5
    mean, scale = fit_normalisation(x)
    k, L = seed003_window(50, fs), seed003_window(500, fs)
    assert (k, L) == (10, 100)
    if odd:
        k, L = 7, 31
    r = np.abs((x - mean) / scale)
    mm = np.array([r[max(0, t - k + 1) : t + 1].max(axis=0) for t in range(r.shape[0])])
    taps = savgol_causal_coeffs(L, 5)
    pad = np.vstack([np.zeros((L - 1, 2)), mm])
    ref = np.array([taps @ pad[t + L - 1 :: -1][:L] for t in range(mm.shape[0])])
    got = envelope(x, fs, "movmax_savgol", mean=mean, scale=scale, movmax_window=k, savgol_window=L)
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-12)


def test_fit_normalisation_gives_unit_amplitude() -> None:
    x = X_LONG * [1.0, 5.0, 0.1] + [2.0, -1.0, 0.0]
    mean, scale = fit_normalisation(x)
    np.testing.assert_allclose(np.abs((x - mean) / scale).max(axis=0), 1.0)


# --------------------------------------------------------------------------------------------
# activation filter (seed 002, eqs. 23-28) and its fit (eq. 29)
# --------------------------------------------------------------------------------------------
def _eq23_loop(e: np.ndarray, g1: float, g2: float, d: int) -> np.ndarray:
    b1, b2 = g1 + g2, g1 * g2
    alpha = 1.0 + b1 + b2
    u = np.zeros_like(e)
    for t in range(e.size):
        et = e[t - d] if t - d >= 0 else 0.0
        u1 = u[t - 1] if t >= 1 else 0.0
        u2 = u[t - 2] if t >= 2 else 0.0
        u[t] = alpha * et - b1 * u1 - b2 * u2
    return u


def test_activation_filter_equals_eq23_loop_and_constraints() -> None:
    e = np.abs(X_LONG[:500, 0])
    for g1, g2, d in [(-0.9, -0.6, 7), (-0.5, 0.3, 0), (0.2, -0.95, 12)]:
        np.testing.assert_allclose(
            activation_filter(e, g1, g2, d), _eq23_loop(e, g1, g2, d), rtol=1e-12, atol=1e-14
        )
        b, a = activation_filter_coeffs(g1, g2, d)
        alpha, beta1, beta2 = b[-1], a[1], a[2]
        assert beta1 == pytest.approx(g1 + g2)  # eq. 24
        assert beta2 == pytest.approx(g1 * g2)  # eq. 25
        assert alpha - beta1 - beta2 == pytest.approx(1.0)  # eq. 28
        assert np.all(np.abs(np.roots(a)) < 1.0)  # eqs. 26-27: stable
        assert b[:-1].sum() == 0.0 and b.size == d + 1  # pure delay d
        step = activation_filter(np.ones(3000), g1, g2, d)
        assert step[-1] == pytest.approx(1.0, abs=1e-12)  # unit DC gain (eq. 28)


def test_activation_nonneg_gammas_never_exceed_input_max() -> None:
    e = np.clip(np.abs(X_LONG[:, 0]) / 3, 0, 1)
    u = activation_filter(e, -0.95, -0.8, 5)
    assert u.min() >= 0.0 and u.max() <= e.max() + 1e-12


@pytest.mark.parametrize("bad", [(1.0, -0.5, 0), (-0.5, -1.2, 0), (0.5, 0.5, -1), (0.1, 0.1, 1.5)])
def test_activation_filter_rejects_invalid(bad: tuple) -> None:
    with pytest.raises(ValueError):
        activation_filter_coeffs(*bad)
    with pytest.raises(ValueError):
        Envelope("activation", 200.0, gamma1=bad[0], gamma2=bad[1], delay=bad[2])


def test_fit_activation_filter_recovers_known_parameters() -> None:
    fs = 100.0
    rng = np.random.default_rng(7)
    raw = scipy.signal.sosfilt(butter_sos(1.0, fs, 2), rng.standard_normal(4000))
    e = np.clip(np.abs(raw) / np.abs(raw).max(), 0, 1)
    true = (-0.85, -0.55, 6)
    force = 3.0 * activation_filter(e, *true) + 0.2 + 1e-4 * rng.standard_normal(e.size)
    p = fit_activation_filter(e, force, fs, max_delay_s=0.12)
    assert p.delay == true[2]
    assert sorted([p.gamma1, p.gamma2]) == pytest.approx(sorted(true[:2]), abs=0.02)
    assert p.gain == pytest.approx(3.0, rel=0.02)
    assert p.offset == pytest.approx(0.2, abs=0.01)
    # the fitted params drive the streaming envelope directly
    env = Envelope("activation", fs, params=p, highpass_hz=None)
    assert env.options_["delay"] == true[2]
    rt = ActivationFilterParams.from_dict(p.to_dict())
    assert rt == p


def test_activation_params_fs_mismatch_raises() -> None:
    p = ActivationFilterParams(-0.5, -0.5, 3, fs=100.0)
    with pytest.raises(ValueError, match="refit"):
        Envelope("activation", 200.0, params=p)


# --------------------------------------------------------------------------------------------
# argument checks
# --------------------------------------------------------------------------------------------
def test_cutoff_beyond_nyquist_raises() -> None:
    with pytest.raises(ValueError, match="Nyquist"):
        Envelope("paper", 4.0)  # 2.5 Hz low-pass at fs = 4 Hz
    with pytest.raises(ValueError, match="Nyquist"):
        Envelope("rectify_lowpass", 30.0)  # 20 Hz high-pass at fs = 30 Hz
    with pytest.raises(ValueError, match="Nyquist"):
        envelope(X_LONG, 200.0, "paper", lowpass_hz=100.0)
    with pytest.raises(ValueError, match="Nyquist"):
        butter_sos(600.0, 1000.0)
    Envelope("rectify_lowpass", 30.0, highpass_hz=None)  # fine without the high-pass


def test_nonfinite_input_names_row_and_column() -> None:
    x = X_LONG[:100].copy()
    x[42, 2] = np.nan
    with pytest.raises(ValueError, match="row 42, column 2"):
        envelope(x, 200.0)
    env = Envelope("paper", 200.0)
    with pytest.raises(ValueError, match="row 42, column 2"):
        env.process(x)


def test_other_argument_errors() -> None:
    with pytest.raises(ValueError, match="kind"):
        Envelope("rms", 200.0)
    with pytest.raises(ValueError, match="unknown option"):
        Envelope("paper", 200.0, lowpas_hz=2.0)
    with pytest.raises(ValueError, match="fs"):
        Envelope("paper", 0.0)
    with pytest.raises(ValueError, match="required"):
        Envelope("paper")
    with pytest.raises(ValueError, match="zero-phase"):
        envelope(X_LONG, 200.0, "activation", causal=False)
    env = Envelope("paper", 200.0)
    env.process(X_LONG[:10])
    with pytest.raises(ValueError, match="channels"):
        env.process(X_LONG[:10, :2])


@pytest.mark.parametrize(
    ("kind", "options"),
    [
        ("paper", {"highpass_hz": None, "ma_window_s": 0.02, "lowpass_hz": 4.0}),
        ("rectify_lowpass", {"highpass_hz": 10.0, "lowpass_order": 4}),
        ("movmax_savgol", {"mean": [0.1, 0.0, -0.2], "scale": 2.0, "savgol_window": 41}),
        ("activation", {"gamma1": -0.6, "gamma2": -0.3, "delay": 4, "scale": [1.0, 2.0, 3.0]}),
    ],
)
def test_typed_options_build_the_same_filter_as_keywords(kind: str, options: dict) -> None:
    cls = {
        "paper": PaperOptions,
        "rectify_lowpass": RectifyLowpassOptions,
        "movmax_savgol": MovmaxSavgolOptions,
        "activation": ActivationOptions,
    }[kind]
    typed = Envelope(cls(**options), 200.0)
    keyed = Envelope(kind, 200.0, **options)
    assert typed.kind == keyed.kind == kind
    assert repr(typed) == repr(keyed)
    assert type(keyed.settings_) is cls
    np.testing.assert_array_equal(typed.process(X_LONG), keyed.process(X_LONG))
    if kind != "activation":
        np.testing.assert_array_equal(
            envelope(X_LONG, 200.0, cls(**options), causal=False),
            envelope(X_LONG, 200.0, kind, causal=False, **options),
        )


def test_options_resolve_rate_dependent_defaults() -> None:
    o = Envelope("movmax_savgol", 200.0).settings_
    assert (o.movmax_window, o.savgol_window) == (seed003_window(50, 200.0), 100)
    assert Envelope("paper", 200.0).options_["ma_window"] == 10  # 50 ms at 200 Hz
    a = Envelope("activation", 1000.0).settings_
    d = default_activation_params(1000.0)
    assert (a.gamma1, a.gamma2, a.delay) == (d.gamma1, d.gamma2, d.delay)
    # the dataclass keeps what the caller gave; only the Envelope's copy is resolved
    assert MovmaxSavgolOptions().savgol_window is None


def test_make_options_names_unknown_and_duplicate_settings() -> None:
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['lowpas_hz'\].*valid: \["):
        make_options("paper", lowpas_hz=2.0)
    with pytest.raises(ValueError, match="do not also pass"):
        Envelope(PaperOptions(), 200.0, lowpass_hz=3.0)
    with pytest.raises(ValueError, match="zero-phase"):
        envelope(X_LONG, 200.0, ActivationOptions(), causal=False)


def test_empty_chunk_is_allowed_and_does_not_change_state() -> None:
    env = Envelope("paper", 200.0)
    a = env.process(X_LONG[:50])
    assert env.process(np.zeros((0, 3))).shape == (0, 3)
    b = env.process(X_LONG[50:100])
    np.testing.assert_allclose(np.vstack([a, b]), envelope(X_LONG[:100], 200.0), atol=1e-12)


def test_input_not_modified() -> None:
    x = X_LONG[:200].copy()
    before = x.copy()
    for kind in KINDS:
        envelope(x, 200.0, kind)
    np.testing.assert_array_equal(x, before)


# --------------------------------------------------------------------------------------------
# CausalLTI / CausalFIR building blocks
# --------------------------------------------------------------------------------------------
@settings(max_examples=10, deadline=None)
@given(sizes=st.lists(st.integers(min_value=0, max_value=700), min_size=1, max_size=12))
def test_causal_lti_matches_scipy_for_any_chunking(sizes: list[int]) -> None:
    fs = 2000.0
    x = np.abs(RNG.normal(size=(4000, 2))) * 1000.0  # count-sized values
    taps = np.full(100, 0.01)
    sos = butter_sos(2.5, fs, 4)
    ref = scipy.signal.sosfilt(sos, scipy.signal.lfilter(taps, [1.0], x, axis=0), axis=0)
    f = CausalLTI.from_sos(sos, 2, taps=taps)
    out, i = [], 0
    for n in sizes:
        out.append(f(x[i : i + n]))
        i += n
    out.append(f(x[i:]))
    y = np.concatenate(out)
    np.testing.assert_allclose(y, ref, rtol=1e-10, atol=1e-9)
    whole = CausalLTI.from_sos(sos, 2, taps=taps)(x)
    np.testing.assert_allclose(y, whole, rtol=1e-13, atol=1e-12 * np.abs(whole).max())


def test_causal_iir_chunking_is_bit_exact_over_a_long_run() -> None:
    # 10^5 samples of a 2.5 Hz low-pass at 2 kHz (poles near 1) in 20-sample chunks.
    x = np.abs(RNG.normal(size=(100_000, 1)))
    sos = butter_sos(2.5, 2000.0, 2)
    f = CausalLTI.from_sos(sos, 1)
    y = np.vstack([f(x[i : i + 20]) for i in range(0, x.shape[0], 20)])
    np.testing.assert_array_equal(y, CausalLTI.from_sos(sos, 1)(x))


def test_causal_fir_equals_convolution() -> None:
    taps = RNG.normal(size=37)
    x = RNG.normal(size=(900, 3))
    ref = np.stack([np.convolve(x[:, c], taps)[: x.shape[0]] for c in range(3)], axis=1)
    f = CausalFIR(taps, 3)
    y = np.vstack([f(x[:333]), f(x[333:334]), f(x[334:])])
    np.testing.assert_allclose(y, ref, rtol=1e-12, atol=1e-12)
