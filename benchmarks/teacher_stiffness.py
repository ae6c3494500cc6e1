"""Numbers of docs/stiffness.md and docs/robots.md for the simulated teacher (run by hand).

    python -m benchmarks.teacher_stiffness

Records the study's demonstrations (button 6, box 5; seeds 0 and 1) into /tmp/teacher_measure,
re-extracts the stiffness from their sEMG as the study does, and prints the clamp shares,
free/contact stiffness and the Spearman rho of joints 1-4.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from hsmmgmr.emg.stiffness import PRESETS
from hsmmgmr.robots.teacher import record_demonstrations
from hsmmgmr.skill import stiffness_from_emg


def main(out_root: str = "/tmp/teacher_measure") -> None:
    """Print the numbers of docs/stiffness.md: clamp shares, free/contact stiffness and the
    Spearman rho of joints 1-4, with the stiffness re-extracted as the study does."""
    for task, n in (("button", 6), ("box", 5)):
        for seed in (0, 1):
            d = Path(out_root) / f"{task}_{seed}"
            demos = record_demonstrations(task, n, seed=seed, out_dir=d, progress=False)
            ks = stiffness_from_emg(
                demos,
                preset=task,
                calibration_rest=d / "calibration_rest.csv",
                calibration_mvc=d / "calibration_mvc.csv",
            )
            lim = PRESETS[task]
            k = np.concatenate(ks)
            f = np.concatenate([np.linalg.norm(dm.force, axis=1) for dm in demos])
            j = 1 if task == "button" else 3
            rho = np.array(
                [
                    [spearmanr(dm.q[:, i], kk[:, i])[0] for i in range(4)]
                    for dm, kk in zip(demos, ks, strict=True)
                ]
            )
            print(f"{task} seed {seed}: attempts {[dm.metadata['attempts'] for dm in demos]}")
            print("  share at K_min j1-7", np.round(np.mean(k <= lim.k_min + 1e-9, axis=0), 3))
            print("  share at K_max j1-7", np.round(np.mean(k >= lim.k_max - 1e-9, axis=0), 3))
            print(
                f"  joint {j + 1}: free {k[f <= 1, j].mean():.1f}, contact "
                f"{k[f > 1, j].mean():.1f} Nm/rad"
            )
            print(
                "  rho j1-4 per demo: mean",
                np.round(rho.mean(0), 2),
                "min",
                np.round(rho.min(0), 2),
            )


if __name__ == "__main__":
    main()
