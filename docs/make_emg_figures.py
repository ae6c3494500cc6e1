"""Figures of docs/emg.md from the real recordings in ../shared/data/emg.

Run from the repository root: ``python docs/make_emg_figures.py``; writes
``docs/figures/emg_stages_uci.png``, ``emg_myo_lag.png``, ``emg_force_openhdemg.png``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

from hsmmgmr._atomic import save_figure
from hsmmgmr.emg import (  # noqa: E402
    Calibration,
    activation_filter,
    cocontraction_index,
    detect_saturation,
    envelope,
    fit_activation_filter,
    stiffness_factor,
)
from hsmmgmr.emg.filters import butter_sos  # noqa: E402
from hsmmgmr.emg.stiffness import DEFAULT_GAMMA1, DEFAULT_GAMMA2  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / ".." / "shared" / "data" / "emg"
OUT = ROOT / "docs" / "figures"


def uci(action: str) -> np.ndarray:
    sub = "Normal" if action in ("Standing", "Clapping", "Handshaking", "Waving") else "Aggressive"
    return np.loadtxt(DATA / "uci_emg_physical_action" / "sub01" / sub / f"{action}.txt")[:, :2]


def fig_stages() -> None:
    fs = 1000.0
    settle = int(fs)
    w = round(0.2 * fs)
    # calibration as in tests/emg/test_real_data.py: rest = Standing, MVC proxy = Pulling+Pushing
    cal = Calibration.from_recordings(
        uci("Standing"), [uci("Pulling"), uci("Pushing")], fs, channel_names=["R-Bic", "R-Tri"]
    )
    x = uci("Elbowing")
    t = np.arange(x.shape[0]) / fs
    clipped = detect_saturation(x, "uci")
    # the first two stages of the causal "paper" envelope: 2nd-order 20 Hz high-pass, |.|
    hp_rect = np.abs(scipy.signal.sosfilt(butter_sos(20.0, fs, 2, "highpass"), x, axis=0))
    env = envelope(x, fs, "paper")
    env_off = envelope(x, fs, "paper", causal=False)
    n = cal.apply(env)
    p = cocontraction_index(n[:, 0], n[:, 1], window=w)
    c = stiffness_factor(p, DEFAULT_GAMMA1, DEFAULT_GAMMA2)

    fig, ax = plt.subplots(5, 1, figsize=(9, 10.5), sharex=True)
    for i, (name, col) in enumerate((("R-Bic", "C0"), ("R-Tri", "C3"))):
        ax[0].plot(t, x[:, i] + (0 if i == 0 else 9000), color=col, lw=0.4, label=name)
        ax[0].plot(
            t[clipped[:, i]], x[clipped[:, i], i] + (0 if i == 0 else 9000), ".", color="k", ms=1.5
        )
        ax[1].plot(t, hp_rect[:, i], color=col, lw=0.3)
        ax[2].plot(t, env[:, i], color=col, lw=1.2, label=f"{name} causal")
        ax[2].plot(t, env_off[:, i], color=col, lw=0.8, ls="--", label=f"{name} zero-phase")
        ax[3].plot(t, n[:, i], color=col, lw=1.0, label=name)
    ax[0].set_ylabel("raw [counts]\n(R-Tri offset +9000)")
    ax[0].set_title(
        "UCI sub01 'Elbowing', 1 kHz: raw -> rectified -> envelope -> p -> c(p); "
        "black dots: samples at the +-4000 rail",
        fontsize=9,
    )
    ax[0].legend(loc="upper right", fontsize=7)
    ax[1].set_ylabel("|high-pass 20 Hz|\n[counts]")
    ax[1].set_ylim(0, 4200)
    ax[2].set_ylabel("envelope [counts]\n(MA 50 ms + LP 2.5 Hz)")
    ax[2].legend(loc="upper right", fontsize=7, ncol=2)
    ax[3].set_ylabel("calibrated\n(rest 0, MVC proxy 1)")
    ax[3].legend(loc="upper right", fontsize=7)
    ax4b = ax[4].twinx()
    ax[4].plot(t, p, color="C2", lw=1.2)
    ax[4].set_ylabel("p (eq. 8, W = 0.2 s)", color="C2")
    ax4b.plot(t, c, color="C4", lw=1.0, ls="--")
    ax4b.set_ylabel(f"c(p) (eq. 9, g1={DEFAULT_GAMMA1:g}, g2={DEFAULT_GAMMA2:g})", color="C4")
    ax[4].set_xlabel("time [s]")
    for a in ax:
        a.axvspan(0, settle / fs, color="0.9", zorder=-1)
    fig.tight_layout()
    save_figure(fig, OUT / "emg_stages_uci.png", dpi=110)
    plt.close(fig)


def fig_myo() -> None:
    fs = 200.0
    d = np.loadtxt(
        DATA / "myo_readings_dataset" / "_readings_right_hand" / "21547-1" / "1.txt", delimiter=","
    )
    x, lab = d[:, :8], d[:, 8] > 0
    t = np.arange(x.shape[0]) / fs
    e_p = envelope(x, fs, "paper").mean(axis=1)
    e_r = envelope(x, fs, "rectify_lowpass").mean(axis=1)
    e_o = envelope(x, fs, "paper", causal=False).mean(axis=1)
    e_m = envelope(x, fs, "movmax_savgol", scale=128.0).mean(axis=1) * 128.0
    fig, ax = plt.subplots(2, 1, figsize=(9, 6))
    for a, (lo, hi) in zip(ax, ((0, 60), (9, 16)), strict=True):
        m = (t >= lo) & (t <= hi)
        a.fill_between(t[m], 0, lab[m] * e_p.max(), color="0.85", step="mid", label="label (cue)")
        a.plot(t[m], e_p[m], label="paper (causal)")
        a.plot(t[m], e_r[m], label="rectify_lowpass 3.6 Hz (causal)")
        a.plot(t[m], e_o[m], ls="--", label="paper zero-phase (offline)")
        a.plot(t[m], e_m[m], lw=0.8, label="movmax_savgol (causal, x128)")
        a.set_ylabel("mean envelope [counts]")
    ax[0].set_title(
        "Myo 200 Hz, session 21547-1, wrist flexion: the envelope follows the cue "
        "with ~0.35 s delay",
        fontsize=9,
    )
    ax[1].legend(fontsize=7, loc="upper right")
    ax[1].set_xlabel("time [s]")
    fig.tight_layout()
    save_figure(fig, OUT / "emg_myo_lag.png", dpi=110)
    plt.close(fig)


def fig_force() -> None:
    fs = 2048.0
    a = np.loadtxt(
        DATA / "openhdemg_vl_trapezoid" / "vl_trapezoid_25pctMVC_2048Hz.csv",
        delimiter=",",
        skiprows=1,
    )
    x = a[:, 2] - a[:, 1]
    force = a[:, 5]
    dec = 16
    e = envelope(x, fs, "paper")[::dec]
    f = force[::dec]
    t = a[::dec, 0]
    p = fit_activation_filter(e, f, fs / dec, skip_s=1.0)
    u = activation_filter(e, p.gamma1, p.gamma2, p.delay)
    s = int(fs / dec)
    g, o = np.polyfit(e[s:], f[s:], 1)
    r_e = np.corrcoef(e[s:], f[s:])[0, 1]
    r_u = np.corrcoef(u[s:], f[s:])[0, 1]
    fig, ax = plt.subplots(figsize=(9, 4))
    ax.plot(t, f, "k", lw=1.5, label="force [%MVC]")
    ax.plot(t, g * e + o, lw=0.8, label=f"linear map of paper envelope (r = {r_e:.3f})")
    ax.plot(
        t,
        p.gain * u + p.offset,
        lw=1.2,
        label=f"activation filter eq. 23, fitted eq. 29 (r = {r_u:.3f}; "
        f"g1={p.gamma1:.3f}, g2={p.gamma2:.3f}, d={p.delay_s * 1e3:.0f} ms)",
    )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("%MVC")
    ax.set_title("openhdemg vastus lateralis, 2048 Hz, differential ch16 - ch15", fontsize=9)
    ax.legend(fontsize=7, loc="lower center")
    fig.tight_layout()
    save_figure(fig, OUT / "emg_force_openhdemg.png", dpi=110)
    plt.close(fig)


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    fig_stages()
    fig_myo()
    fig_force()
    print(f"wrote figures to {OUT}")


if __name__ == "__main__":
    main()
