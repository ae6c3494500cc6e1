"""Worked example of docs/models.md: HSMM + GMR on the handwriting letter C.

``python -m benchmarks.hsmm_figure [--out docs/figures/hsmm_letter_c.png]`` fits an 8-state HSMM to
[position, velocity] of 13 demonstrations of the letter C (pbdlib's 2Dletters, see
``../shared/data/2Dletters/README.md``), reproduces the velocity of the held-out 14th demo from its
positions (forward variable on the position dims + GMR), and draws: the demonstrations with the
states' position ellipses, the forward variable h_t, and the reproduced vs. recorded velocity.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

from hsmmgmr._atomic import save_figure

ROOT = pathlib.Path(__file__).resolve().parents[1]
DATA = (ROOT / ".." / "shared" / "data" / "2Dletters").resolve()


def load_letter(name: str = "C"):
    from scipy.io import loadmat

    d = loadmat(DATA / f"{name}.mat")["demos"][0]
    return [np.hstack([x["pos"][0][0].T, x["vel"][0][0].T]) for x in d]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures" / "hsmm_letter_c.png"))
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hsmmgmr.models import HSMM

    demos = load_letter("C")
    train, test = demos[:-1], demos[-1]
    m = HSMM(n_states=8, seed=0).fit(train, n_iter=100, tol=1e-8)
    h = m.forward(test[:, :2], [0, 1])
    y, cov = m.regress(test[:, :2], [0, 1], [2, 3], return_cov=True)
    err = np.sqrt(np.mean(np.sum((y - test[:, 2:]) ** 2, 1)))
    print(
        f"K=8, d_max={m.max_duration_}, {m.n_iter_} EM iterations, "
        f"final log-likelihood {m.log_likelihood_history_[-1]:.2f}; "
        f"held-out velocity RMS error {err:.2f}"
    )

    fig, ax = plt.subplots(1, 3, figsize=(11, 3.4))
    for z in train:
        ax[0].plot(z[:, 0], z[:, 1], color="0.75", lw=0.8)
    ax[0].plot(test[:, 0], test[:, 1], color="k", lw=1.5, label="held-out demo")
    tt = np.linspace(0, 2 * np.pi, 60)
    colors = plt.cm.viridis(np.linspace(0, 1, m.n_states))
    for k in range(m.n_states):
        c = m.params_.covs[k, :2, :2]
        w, V = np.linalg.eigh(c)
        e = m.params_.means[k, :2, None] + 2 * V @ (np.sqrt(w)[:, None] * [np.cos(tt), np.sin(tt)])
        ax[0].plot(e[0], e[1], color=colors[k], lw=1.2)
    ax[0].set_title("demos and states (2 sd, position)")
    ax[0].set_aspect("equal")
    ax[0].legend(fontsize=7, loc="lower right")
    for k in range(m.n_states):
        ax[1].plot(h[:, k], color=colors[k])
    ax[1].set_title("forward variable $h_t$ from position")
    ax[1].set_xlabel("t [samples]")
    for j, name in enumerate(("$\\dot x$", "$\\dot y$")):
        sd = np.sqrt(cov[:, j, j])
        ax[2].fill_between(np.arange(len(y)), y[:, j] - 2 * sd, y[:, j] + 2 * sd, alpha=0.2)
        ax[2].plot(test[:, 2 + j], color="k", lw=1)
        ax[2].plot(y[:, j], lw=1.2, label=f"GMR {name}")
    ax[2].set_title(f"velocity: recorded (black) vs GMR, RMS err {err:.1f}")
    ax[2].set_xlabel("t [samples]")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out, dpi=80)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
