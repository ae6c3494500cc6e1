"""Write the 2-joint planar-arm example of docs/own_data.md (run from the repository root).

    python tests/data/planar/make_planar_demos.py

Three demonstrations of a reach with the arm of ``tests/data/robots/planar_2link.urdf``
(shoulder 0 -> 0.6 rad, elbow 0.4 -> 0.9 rad, minimum jerk, 2.0-2.4 s, joints at 100 Hz) with
raw biceps/triceps sEMG at 200 Hz whose co-contraction rises towards the end of the reach
(the person stiffens the arm there), in ``demos/reach_*.csv``, plus a rest and an MVC
calibration recording (``calibration_*.csv``). The sEMG is synthetic
(:func:`hsmmgmr.emg.synthesize_emg`, seeded), so this example shows the toolkit's path on a
non-Panda arm, not a person's behaviour.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hsmmgmr.data import Demonstration, EMGRecording, write_demo, write_emg_recording
from hsmmgmr.emg.synth import synthesize_emg

OUT = Path(__file__).resolve().parent
FS_EMG = 200.0


def _min_jerk(u: np.ndarray) -> np.ndarray:
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def main() -> None:
    (OUT / "demos").mkdir(exist_ok=True)
    rng = np.random.default_rng(7)
    for m in range(3):
        T = 2.0 + 0.2 * m
        t = np.round(np.arange(0.0, T + 1e-9, 0.01), 6)
        s = _min_jerk(t / T)
        q = np.column_stack([0.6 * s + 0.02 * m, 0.4 + 0.5 * s - 0.01 * m])
        te = np.round(np.arange(0.0, T + 1e-9, 1.0 / FS_EMG), 6)
        se = _min_jerk(te / T)
        # co-contraction: low in free motion, both muscles up in the last third of the reach
        stiff = 0.08 + 0.45 * np.clip((se - 0.6) / 0.4, 0.0, 1.0) + 0.02 * rng.standard_normal()
        act = np.column_stack([stiff + 0.05 * np.sin(np.pi * se), 0.9 * stiff])
        emg = synthesize_emg(np.clip(act, 0, 1), FS_EMG, seed=100 + m)
        d = Demonstration(
            time=t, q=q, emg=emg, emg_time=te, emg_columns=("biceps", "triceps"), emg_kind="raw"
        )
        write_demo(OUT / "demos" / f"reach_{m}.csv", d)
    te = np.round(np.arange(0.0, 3.0, 1.0 / FS_EMG), 6)
    for name, level in (("rest", 0.03), ("mvc", 1.0)):
        act = np.full((te.size, 2), level)
        emg = synthesize_emg(act, FS_EMG, seed=1 if name == "rest" else 2)
        rec = EMGRecording(time=te, emg=emg, emg_columns=("biceps", "triceps"), emg_kind="raw")
        write_emg_recording(OUT / f"calibration_{name}.csv", rec)


if __name__ == "__main__":
    main()
