"""2Dletters protocol (all 26 letters; benchmarks/letters.py, docs/models.md "2Dletters").

One module fixture fits, per letter, HSMM(8, d_max=63) (n_iter=100, tol=1e-8, as the letter-C
test), a time-free GMM(8) and a DMP on the training demos (all but the last) and evaluates them
on the held-out last demo. Measured cost on the 2-core VM (other jobs running): 74-84 s for
the 26 letters; the HSMM fits dominate, mostly jit compilation (one per distinct number of
demos, 7 of them), so tol=1e-6 would save little.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.letters import (
    DATA,
    DT,
    LETTERS,
    dtw_mean_distance,
    evaluate_letter,
    fit_dmp,
    fit_hsmm,
    load_letter,
    sample_step,
)

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not all((DATA / f"{L}.mat").exists() for L in LETTERS),
        reason="2Dletters data not available",
    ),
]
SQRT2 = np.sqrt(2.0)


@pytest.fixture(scope="module")
def rows():
    return [evaluate_letter(L) for L in LETTERS]


def _mean(rows, key):
    return float(np.mean([r[key] for r in rows]))


def test_sample_step_is_10ms():
    """``vel`` is ``np.gradient(pos, 0.01)`` exactly (relative residual ~1e-16 on all letters),
    so the closed loop integrates ``x <- x + 0.01 v``."""
    dt, res = sample_step([z for L in LETTERS for z in load_letter(L)])
    assert dt == pytest.approx(DT, rel=1e-12)
    assert res < 1e-12


def test_velocity_rmse_all_letters(rows):
    """Mean over the 26 letters of the held-out velocity RMSE.

    Units: the issue's reference numbers are per-component RMSEs (sqrt of the mean over samples
    AND the 2 components, = Euclidean RMSE / sqrt 2). The time-indexed mean-velocity baseline
    involves no model: recomputed here from the .mat files (the sample-wise mean training
    velocity against the held-out one), it is the benchmark's to 1e-12 and the issue's
    reference 10.01 to its last digit (measured 10.0047 per component, 14.149 Euclidean; the
    issue's value came from another implementation of the protocol, so not to its rounding).
    Measured (per component): HSMM 8.631 (issue: 8.65), the same models weighed by the old
    segment-end alpha 10.284 (issue: 10.51). Asserted: below pbdlib-python's 8.70 (issue's
    number; our margin 0.07 = 0.8 %), below the baseline, and the filtered h better than the
    segment-end alpha by more than 1.0 (measured 1.65). The HSMM beats the baseline on 20 of
    26 letters (not asserted).
    """
    hsmm = _mean(rows, "rmse") / SQRT2
    base = _mean(rows, "rmse_base") / SQRT2
    alpha = _mean(rows, "rmse_alpha") / SQRT2
    per_letter = []
    for L in LETTERS:
        demos = load_letter(L)
        v_mean = np.mean([z[:, 2:] for z in demos[:-1]], axis=0)
        per_letter.append(np.sqrt(np.mean(np.sum((v_mean - demos[-1][:, 2:]) ** 2, axis=1))))
    assert base == pytest.approx(float(np.mean(per_letter)) / SQRT2, rel=1e-12)
    assert abs(base - 10.01) < 0.01  # the reference, to its last digit
    assert hsmm < 8.70
    assert hsmm < base
    assert alpha - hsmm > 1.0


def test_closed_loop_machinery():
    """Letter C: the closed-loop path is what the batch regression gives along that same path
    (x_{t+1} - x_t = DT * regress(x_{1..t})_t: the online regressor is the batch one); the DMP
    starts at the held-out start and ends near the mean training goal; the DTW metric equals the
    one computed from experiments.common.dtw_path."""
    from benchmarks.letters import integrate

    demos = load_letter("C")
    train, test = demos[:-1], demos[-1]
    m = fit_hsmm(train)
    r = m.online_regressor([0, 1], [2, 3])
    path = integrate(r.step, test[0, :2], test.shape[0])
    v = m.regress(path[:-1], [0, 1], [2, 3])
    np.testing.assert_allclose(np.diff(path, axis=0), DT * v, rtol=1e-9, atol=1e-12)
    dmp, t = fit_dmp(train)
    y = dmp.rollout(t, y0=test[0, :2])
    np.testing.assert_array_equal(y[0], test[0, :2])
    goal = np.mean([z[-1, :2] for z in train], axis=0)
    np.testing.assert_allclose(dmp.goal_, goal, rtol=1e-12)
    assert np.linalg.norm(y[-1] - goal) < 0.5  # 1.9 % of the letter's ~26 extent

    from experiments.common import dtw_path

    ia, ib = dtw_path(path, test[:, :2])
    ref = float(np.mean(np.linalg.norm(path[ia] - test[ib, :2], axis=1)))
    assert dtw_mean_distance(path, test[:, :2]) == pytest.approx(ref, rel=1e-12)


@pytest.mark.xfail(
    strict=True,
    reason="measured: WITHOUT the variance floor the HSMM closed loop diverges on some "
    "letters (A, B; T, G, J, F drift): "
    "mean DTW 7.93 vs time-free GMR 2.49, end error 36.9 vs 4.75 (medians 0.79 vs 1.67 and "
    "1.28 vs 1.40 favour the HSMM); see docs/models.md",
)
def test_closed_loop_hsmm_beats_time_free_gmr(rows):
    """Acceptance item: integrated from the held-out start with the ONLINE regressor, the HSMM
    must beat time-free GMR (GMM(8) on [x, v], v* = GMR(x)) on the mean over 26 letters of both
    the DTW path error and the end-point error. It does not (measured, see the xfail reason):
    when the integrated x leaves the demonstrations inside a state, the filter keeps that state
    (the others explain x even worse) and the state's linear GMR term extrapolates with positive
    feedback, so x runs away (A: from the apex, B: to 881 units). Strict: this turns into a
    failure the day it passes, so the xfail must then be removed."""
    assert _mean(rows, "dtw_hsmm") < _mean(rows, "dtw_gmr")
    assert _mean(rows, "end_hsmm") < _mean(rows, "end_gmr")


def test_skill_floor_closed_loop_beats_time_free_gmr(rows):
    """The acceptance item, with the skill's variance floor rule (``Skill(var_floor="auto")``:
    the across-demo variance of each column at the same normalised time;
    ``benchmarks.letters.skill_floor``). The floor keeps a state from explaining an x that has
    left the demonstrations better than its neighbours do and bounds the gains: the run-aways
    of the unfloored model (A, B) are gone.
    Measured (means over 26 letters): DTW 0.768 vs GMR 2.485, end 1.908 vs 4.751; open loop
    9.210 per component (unfloored 8.631, pbdlib 8.70: the floor on the velocity columns
    smooths the regressed profile), still below the baseline 10.005. Positions-only floor
    (ablation): DTW 0.790, end 2.353, open loop 8.706. Asserted: both closed-loop means below
    half of GMR's, for both floors; open loop below the baseline."""
    for tag in ("floor", "floorx"):
        assert _mean(rows, f"dtw_hsmm_{tag}") < 0.5 * _mean(rows, "dtw_gmr"), tag
        assert _mean(rows, f"end_hsmm_{tag}") < 0.5 * _mean(rows, "end_gmr"), tag
        assert _mean(rows, f"rmse_{tag}") < _mean(rows, "rmse_base"), tag


def test_closed_loop_ranking_of_the_methods(rows):
    """The table of docs/models.md as relative claims (means over 26 letters): the DMP (given
    the time and the mean goal) is the best of DMP, HSMM-GMR and time-free GMR on both metrics;
    the unfloored HSMM-GMR is better than time-free GMR on the median letter but worse on the
    mean, because a few letters run away (docs/models.md; measured medians 0.787 vs 1.665,
    means 7.933 vs 2.485; the three worst letters 138.6, 40.7 and 4.7 of the sum 206.3)."""
    for metric in ("dtw", "end"):
        dmp = _mean(rows, f"{metric}_dmp")
        assert dmp < min(_mean(rows, f"{metric}_hsmm"), _mean(rows, f"{metric}_gmr")), metric
    med = {k: float(np.median([r[k] for r in rows])) for k in ("dtw_hsmm", "dtw_gmr")}
    assert med["dtw_hsmm"] < med["dtw_gmr"]
    assert _mean(rows, "dtw_hsmm") > _mean(rows, "dtw_gmr")
    # the run-aways dominate its mean: its three worst letters carry more than half the sum
    worst = sorted(r["dtw_hsmm"] for r in rows)[-3:]
    assert sum(worst) > 0.5 * sum(r["dtw_hsmm"] for r in rows)


#: GOLDEN NUMBERS, not references: the means over 26 letters of `python -m benchmarks.letters`
#: as measured at the commit of docs/models.md's table (the numbers that table prints).
#: Regenerate: `OPENBLAS_NUM_THREADS=1 python -m benchmarks.letters` and copy its "mean" row
#: into this dict and into the table of docs/models.md.
GOLDEN_MEANS = {
    "dtw_hsmm": 7.933,
    "dtw_gmr": 2.485,
    "dtw_dmp": 0.441,
    "end_gmr": 4.751,
    "end_dmp": 0.792,
    "dtw_lqt": 0.477,
    "end_lqt": 0.837,
    "dtw_lqt_ess": 0.497,
    "end_lqt_ess": 0.820,
}


def test_golden_closed_loop_means_of_the_docs_table(rows):
    """GOLDEN NUMBERS (see GOLDEN_MEANS: measured, not derived; regenerate with
    ``OPENBLAS_NUM_THREADS=1 python -m benchmarks.letters``): the closed-loop means that
    docs/models.md prints, so that a change of the protocol or the methods does not leave the
    table behind unnoticed. 2 % is a guard band, not an error estimate: EM fits and closed loops
    move with rounding between machines and library versions, the unfloored HSMM-GMR's mean
    (driven by a few diverging letters) most."""
    for k, w in GOLDEN_MEANS.items():
        assert _mean(rows, k) == pytest.approx(w, rel=0.02), k


def test_tracker_on_letter_c_follows_the_plan_and_returns_after_a_push():
    """``online_tracker`` on 2Dletters' C: the closed-loop path is the tracker's plan (each
    point the plan's next position from the previous one, its own velocity carried); it
    follows the held-out demo more closely than HSMM-GMR and time-free GMR, nominal and pushed
    sideways, and after the push it comes back: its end error is below a quarter of the push
    (PUSH_STEPS steps of PUSH_STEP, 7.07 units in all). Measured on C: DTW 0.453 (HSMM-GMR
    0.544, GMR 0.531), pushed 1.591 (1.889, 1.914) with end error 1.332 (2.244, 2.476)."""
    from benchmarks.letters import PUSH_STEP, PUSH_STEPS, final_state, fit_gmm, integrate, track

    demos = load_letter("C")
    train, test = demos[:-1], demos[-1]
    m = fit_hsmm(train)
    fin = final_state(m, train)
    x0, ref, n = test[0, :2], test[:, :2], test.shape[0]
    path = track(m, x0, n, final=fin)
    tr = m.online_tracker([0, 1], [2, 3], DT, final_state=fin)
    for t in range(5):
        np.testing.assert_allclose(tr.step(path[t])[0], path[t + 1], rtol=0, atol=1e-12)
    gmm = fit_gmm(train)
    push_size = PUSH_STEPS * float(np.linalg.norm(PUSH_STEP))
    for push in (False, True):
        paths = {
            "lqt": path if not push else track(m, x0, n, push=True, final=fin),
            "hsmm": integrate(m.online_regressor([0, 1], [2, 3]).step, x0, n, push=push),
            "gmr": integrate(lambda x: gmm.predict(x[None], [0, 1], [2, 3])[0], x0, n, push=push),
        }
        dtw = {k: dtw_mean_distance(p, ref) for k, p in paths.items()}
        end = {k: float(np.linalg.norm(p[-1] - ref[-1])) for k, p in paths.items()}
        assert dtw["lqt"] < min(dtw["hsmm"], dtw["gmr"]), (push, dtw)
        if push:
            assert end["lqt"] < min(end["hsmm"], end["gmr"]), end
            assert end["lqt"] < 0.25 * push_size, end


def test_tracker_under_the_push_all_letters(rows):
    """Acceptance (issue 19): pushed sideways (+0.5 / -0.5 a step for 10 steps at 30 % of the
    motion), the tracker (H and R by its rule) keeps mean end error <= 1.5 and DTW <= 1.2, far
    below HSMM-GMR's. Measured means: tracker DTW 0.988 / end 0.991; HSMM-GMR 5.000 / 9.484,
    its contracting gains 2.590 / 4.867, time-free GMR 3.632 / 6.074; with the skills'
    evidence weight (``lqt_ess``) 0.992 / 0.948."""
    for lqt in ("lqt", "lqt_ess"):
        assert _mean(rows, f"end_{lqt}_push") <= 1.5, lqt
        assert _mean(rows, f"dtw_{lqt}_push") <= 1.2, lqt
        for other in ("hsmm", "hsmm_c", "gmr"):
            assert _mean(rows, f"dtw_{lqt}_push") < 0.5 * _mean(rows, f"dtw_{other}_push"), other
            assert _mean(rows, f"end_{lqt}_push") < 0.5 * _mean(rows, f"end_{other}_push"), other


def test_tracker_is_the_best_position_driven_reproduction(rows):
    """Nominal closed loop: the tracker beats every HSMM-GMR variant and time-free GMR on both
    means (measured DTW 0.477 / end 0.837 against the floored HSMM-GMR's 0.768 / 1.908, the
    contracting gains' 1.007 / 3.296, GMR's 2.482 / 4.752); the same with the skills' evidence
    weight (``lqt_ess``, 0.497 / 0.820)."""
    for lqt in ("lqt", "lqt_ess"):
        for other in ("hsmm", "hsmm_floor", "hsmm_floorx", "hsmm_c", "gmr"):
            assert _mean(rows, f"dtw_{lqt}") < _mean(rows, f"dtw_{other}"), (lqt, other)
            assert _mean(rows, f"end_{lqt}") < _mean(rows, f"end_{other}"), (lqt, other)


@pytest.mark.xfail(
    strict=True,
    reason="measured: the tracker's mean DTW 0.477 and end error 0.837 (0.497 / 0.820 with the "
    "skills' evidence weight) stay above the DMP's 0.441 / 0.792 (the DMP is given the time "
    "and the mean goal; medians 0.460 / 0.809 vs 0.436 / 0.637); see docs/models.md",
)
def test_tracker_matches_the_dmp(rows):
    """Acceptance item of issue 19: the tracker with its rule-chosen H and R at or below the
    DMP's mean DTW and end error. Not met (xfail reason); strict, so that it fails the day it
    passes."""
    assert any(
        _mean(rows, f"dtw_{lqt}") <= _mean(rows, "dtw_dmp")
        and _mean(rows, f"end_{lqt}") <= _mean(rows, "end_dmp")
        for lqt in ("lqt", "lqt_ess")
    )
