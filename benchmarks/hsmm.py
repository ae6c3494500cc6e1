"""HSMM benchmark on the standard workload of issue 2.

``OPENBLAS_NUM_THREADS=1 python -m benchmarks.hsmm`` prints, for seed 0, M = 6 demos x T = 1000
x D = 14 (7 smooth joint angles + velocities; each demo time-warped, +-5 % gain, small noise),
K = 15, d_max = 167:

* for each kernel backend (``"ffi"``: the compiled kernel, when built; ``"jax"``: the pure-JAX
  kernels), interleaved in one run: compile time of the EM kernel (first call minus a
  steady-state call), best and median steady-state time of one EM iteration, time of
  ``forward`` over T = 1000 and its first call,
* the compiled EM iteration again with the demonstrations split over 2 threads
  (``hsmmgmr.models.set_num_threads(2)``; the default is 1), when the machine has 2 CPUs,
* dynamax's plain-HMM EM (``GaussianHMM``, full covariances, float64) on the same data in the
  same run when dynamax is importable, and the ratio HSMM EM / dynamax EM (target <= 0.7) for
  each of the above;
  without dynamax the last measured ratio is printed, marked as such,
* median / p99 latency of one online control tick: filter step + GMR for BOTH models of the
  method (model 1 on [q, dq] with K = 15, model 2 on [q, k] with K = 20, as in the button
  study; D = 14 each, in_dims = the 7 q columns),
* peak memory of fitting a single T = 100 000 demo (``--long``; d_max = 167, 3 EM iterations).

Options: ``--quick`` (fewer repetitions), ``--long`` (also the T = 100 000 memory run, in a
subprocess so that its peak RSS is its own). Timings are best-of-N (the minimum: the machine
is shared, and the minimum is the least disturbed run) with the median beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import warnings

import numpy as np

K_STIFFNESS = 20  # states of the button study's stiffness model (its motion model has 15)

# The last ratio measured with dynamax installed (printed when dynamax is not importable):
# python -m benchmarks.hsmm, both in one run; see docs/performance.md (fourth round; on the
# Intel VM of the third round it was 10.64 / 16.79 ms).
LAST_DYNAMAX = {
    "date": "2026-12-22 10:21, idle AMD EPYC VM, commit 83801d3",
    "hsmm_em_ms": 12.50,
    "dynamax_em_ms": 16.80,
}


def workload(seed: int = 0, n_demos: int = 6, T: int = 1000, n_joints: int = 7, kind: str = "dq"):
    """Synthetic demonstrations: (T, 2 * n_joints) arrays [q, dq] (or [q, k] with kind='k').

    Joint angles are sums of a few smooth sinusoid-like bumps; each demo is time-warped by a
    random monotone warp, scaled by a gain in [0.95, 1.05] and gets small Gaussian noise.
    Velocities are finite differences (per sample); the stiffness channel of ``kind='k'`` is a
    smooth positive function of q.
    """
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, T)
    A = rng.uniform(0.3, 1.0, (n_joints, 3))
    F = rng.uniform(0.5, 2.0, (n_joints, 3))
    P = rng.uniform(0, 2 * np.pi, (n_joints, 3))
    demos = []
    for _ in range(n_demos):
        a = rng.uniform(-0.15, 0.15)
        warp = s + a * s * (1 - s) * 4  # monotone for |a| < 0.25
        warp = (warp - warp[0]) / (warp[-1] - warp[0])
        g = rng.uniform(0.95, 1.05)
        q = g * np.sum(A[None] * np.sin(2 * np.pi * F[None] * warp[:, None, None] + P[None]), -1)
        q += 0.002 * rng.standard_normal(q.shape)
        dq = np.gradient(q, axis=0) * T  # per unit of normalised time
        if kind == "k":
            other = 50.0 + 20.0 * np.tanh(q) + 0.2 * rng.standard_normal(q.shape)
        else:
            other = dq
        demos.append(np.hstack([q, other]))
    return demos


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def long_run(T: int = 100_000, d_max: int = 167, n_iter: int = 3) -> dict:
    from hsmmgmr.models import HSMM

    demo = workload(seed=0, n_demos=1, T=T)[0]
    base = _peak_rss_mb()
    t0 = time.perf_counter()
    m = HSMM(n_states=15, max_duration=d_max).fit([demo], n_iter=n_iter, tol=0.0)
    dt = time.perf_counter() - t0
    return {
        "T": T,
        "d_max": d_max,
        "n_iter": m.n_iter_,
        "fit_s": dt,
        "peak_rss_mb": _peak_rss_mb(),
        "rss_before_fit_mb": base,
        "finite": bool(np.all(np.isfinite(m.params_.means))),
    }


def _pad(demos, d_max: int):
    from hsmmgmr.models import _hsmm_ops as ops

    B = ops.block_size(d_max)
    T = -(-max(len(z) for z in demos) // B) * B
    Z = np.zeros((len(demos), T, demos[0].shape[1]))
    for m, z in enumerate(demos):
        Z[m, : len(z)] = z
    return Z, np.array([len(z) for z in demos], dtype=np.int32)


def em_timings(demos, K: int, d_max: int, backends, n_rep: int) -> dict:
    """Wall time of one EM iteration (``_hsmm_ops.em_step``) per backend, interleaved.

    A backend ``"ffi/Nt"`` is the compiled one with ``set_num_threads(N)`` for its calls.
    Start: the model after one EM iteration from its own initialisation (k-means, seed 0).
    Returns {backend: {"first": s, "min": s, "median": s}}.
    """
    import jax
    import jax.numpy as jnp

    from hsmmgmr.models import HSMM, HSMMParams, _ffi
    from hsmmgmr.models import _hsmm_ops as ops
    from hsmmgmr.models._jax import x64

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # one iteration does not converge: not the point here
        start = HSMM(n_states=K, max_duration=d_max, seed=0).fit(demos, n_iter=1).params_
    Z, L = _pad(demos, d_max)
    reg = 1e-6 * np.var(np.concatenate(demos), axis=0)
    out = {b: {"times": []} for b in backends}
    threads0 = _ffi.get_num_threads()

    def call(b):
        name, _, nt = b.partition("/")
        if name == "ffi":
            _ffi.set_num_threads(int(nt[:-1]) if nt else threads0)
        return ops.em_step(p0, Zj, Lj, Rj, V, d_max=d_max, backend=name)

    with x64():
        p0 = HSMMParams(*(jnp.asarray(a) for a in start))
        Zj, Lj, Rj, V = jnp.asarray(Z), jnp.asarray(L), jnp.asarray(reg), jnp.asarray(1.0)
        try:
            for b in backends:
                t0 = time.perf_counter()
                jax.block_until_ready(call(b))
                out[b]["first"] = time.perf_counter() - t0
            for _ in range(n_rep):
                for b in backends:
                    t0 = time.perf_counter()
                    jax.block_until_ready(call(b))
                    out[b]["times"].append(time.perf_counter() - t0)
        finally:
            _ffi.set_num_threads(threads0)
    for b in backends:
        t = out[b].pop("times")
        out[b]["min"], out[b]["median"] = float(np.min(t)), float(np.median(t))
    return out


def kernel_timings(demos, K: int, d_max: int, n_rep: int) -> dict | None:
    """Best wall time (s) of the compiled kernel's two custom calls alone (forward; backward
    with all expected statistics) on the padded workload, at the parameters of
    :func:`em_timings`' start; None when the extension is not available."""
    import jax
    import jax.numpy as jnp

    from hsmmgmr.models import HSMM, HSMMParams, _ffi
    from hsmmgmr.models import _hsmm_ops as ops
    from hsmmgmr.models._jax import x64

    if not _ffi.available():
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start = HSMM(n_states=K, max_duration=d_max, seed=0).fit(demos, n_iter=1).params_
    Z, L = _pad(demos, d_max)
    out = {}
    with x64():
        p = HSMMParams(*(jnp.asarray(a) for a in start))
        tab = ops.make_tables(p, d_max)
        Lj = jnp.asarray(L)
        valid = jnp.arange(Z.shape[1])[None, :] < Lj[:, None]
        lb = ops.gaussian_logpdf(jnp.asarray(Z), p.means, p.covs) * valid[..., None]
        fwd = jax.jit(lambda lb: _ffi.forward(lb, tab.init, tab.trans, tab.hazard, tab.cont))
        bwd = jax.jit(lambda lb, a, e: _ffi.backward(lb, Lj, a, e, tab.init, tab.trans, tab.pmf))
        a, e, _ = jax.block_until_ready(fwd(lb))
        jax.block_until_ready(bwd(lb, a, e))
        for name, fn, args in (("forward", fwd, (lb,)), ("backward", bwd, (lb, a, e))):
            ts = []
            for _ in range(n_rep):
                t0 = time.perf_counter()
                jax.block_until_ready(fn(*args))
                ts.append(time.perf_counter() - t0)
            out[name] = float(np.min(ts))
    return out


def dynamax_em_time(demos, K: int, n_rep: int) -> float | None:
    """Best wall time of one EM iteration of dynamax's ``GaussianHMM`` (full covariances,
    float64, k-means start) on the same demonstrations, or None without dynamax.

    The iteration is dynamax's own ``fit_em`` step (vmapped ``e_step`` over the demos,
    ``log_prior``, ``m_step``) jitted once and called once per iteration, as the HSMM's
    ``em_step`` is (``fit_em`` itself re-compiles its loop at every call).
    """
    try:
        from dynamax.hidden_markov_model import GaussianHMM
    except ImportError:
        return None
    from functools import partial

    import jax
    import jax.numpy as jnp

    from hsmmgmr.models._jax import x64

    with x64():
        E = jnp.asarray(np.stack(demos))
        hmm = GaussianHMM(K, E.shape[-1])
        params, props = hmm.initialize(
            jax.random.PRNGKey(0), method="kmeans", emissions=E.reshape(-1, E.shape[-1])
        )
        m_state = hmm.initialize_m_step_state(params, props)

        @jax.jit
        def step(params, m_state):
            stats, lls = jax.vmap(partial(hmm.e_step, params))(E, None)
            lp = hmm.log_prior(params) + lls.sum()
            params, m_state = hmm.m_step(params, props, stats, m_state)
            return params, m_state, lp

        p, s, _ = jax.block_until_ready(step(params, m_state))
        ts = []
        for _ in range(n_rep):
            t0 = time.perf_counter()
            p, s, _ = jax.block_until_ready(step(p, s))
            ts.append(time.perf_counter() - t0)
    return float(np.min(ts))


def _print(rows, K: int, d_max: int) -> None:
    import jax

    from hsmmgmr.models import _ffi

    w = max(len(r[0]) for r in rows)
    print(
        f"HSMM benchmark: M=6 x T=1000 x D=14, K={K}, d_max={d_max}, seed 0, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, "
        f"jax {jax.__version__} on {jax.devices()[0].platform}"
    )
    print(_ffi.status())
    print(f"load average at the end: {os.getloadavg()[0]:.2f} (on {os.cpu_count()} cores)")
    print(f"{'quantity'.ljust(w)}  {'value':>10}  unit  target  (min = best of N: shared machine)")
    for name, val, unit, tgt in rows:
        print(f"{name.ljust(w)}  {val:10.3f}  {unit:4s}  {tgt}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--long", action="store_true", help="also the T=100000 peak-memory run")
    ap.add_argument("--em-only", action="store_true", help="only the EM rows (and dynamax)")
    ap.add_argument("--long-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.long_child:
        print(json.dumps(long_run()))
        return 0

    from hsmmgmr.models import HSMM, _ffi

    K, d_max = 15, 167
    demos1 = workload(seed=0, kind="dq")
    demos2 = workload(seed=0, kind="k")
    rows = []
    n_rep = 5 if args.quick else 20
    backends = ["ffi", "jax"] if _ffi.available() else ["jax"]

    # --- EM: compile + steady state, backends interleaved ------------------------------------
    # the compiled passes with the demonstrations split over 2 threads (set_num_threads; the
    # default is 1), interleaved with the others: worth it on real cores, not on SMT siblings
    n_thr = min(2, os.cpu_count() or 1)
    threaded = [f"ffi/{n_thr}t"] if "ffi" in backends and n_thr > 1 else []
    em = em_timings(demos1, K, d_max, backends + threaded, n_rep)
    for b in backends:
        rows.append(
            (
                f"[{b}] compile (first EM call - steady)",
                em[b]["first"] - em[b]["min"],
                "s",
                "<= 2 s",
            )
        )
        rows.append((f"[{b}] EM iteration (min wall)", em[b]["min"] * 1e3, "ms", ""))
        rows.append((f"[{b}] EM iteration (median wall)", em[b]["median"] * 1e3, "ms", ""))
    kern = kernel_timings(demos1, K, d_max, n_rep)
    if kern is not None:
        for name, v in kern.items():
            rows.append((f"[ffi] {name} custom call alone, 6 demos (min)", v * 1e3, "ms", ""))
    for b in threaded:
        rows.append((f"[{b}] EM iteration (min wall)", em[b]["min"] * 1e3, "ms", ""))
        rows.append((f"[{b}] EM iteration (median wall)", em[b]["median"] * 1e3, "ms", ""))
    dyn = dynamax_em_time(demos1, K, n_rep)
    if dyn is not None:
        rows.append(("dynamax GaussianHMM EM iteration (min wall, f64)", dyn * 1e3, "ms", ""))
        for b in backends + threaded:
            rows.append(
                (f"[{b}] HSMM EM / dynamax EM (same run)", em[b]["min"] / dyn, "", "<= 0.7")
            )
    else:
        last = LAST_DYNAMAX
        rows.append(
            (
                f"dynamax not importable; last measured ratio ({last['date']})",
                last["hsmm_em_ms"] / last["dynamax_em_ms"],
                "",
                "<= 0.7",
            )
        )

    if args.em_only:
        _print(rows, K, d_max)
        return 0

    # --- fit both models (for forward and the control tick) -------------------------------
    t0 = time.perf_counter()
    m1 = HSMM(n_states=K, max_duration=d_max).fit(demos1, n_iter=30 if args.quick else 100)
    t_fit = time.perf_counter() - t0
    # model 2 with the button study's sizes (motion K = 15, stiffness K = 20: the tick then
    # stacks members of different K, as the study's policy does)
    m2 = HSMM(n_states=K_STIFFNESS, max_duration=d_max).fit(
        demos2, n_iter=30 if args.quick else 100
    )
    rows.append((f"fit model 1 ({m1.n_iter_} iterations, incl. compile)", t_fit, "s", ""))
    qdims = list(range(7))
    odims = list(range(7, 14))
    x = demos1[0]
    for b in backends:
        m1.backend = b
        t0 = time.perf_counter()
        m1.forward(x, qdims)  # compile
        first = time.perf_counter() - t0
        ft = []
        for _ in range(5 if args.quick else 30):
            t0 = time.perf_counter()
            m1.forward(x, qdims)
            ft.append(time.perf_counter() - t0)
        rows.append((f"[{b}] forward over T=1000 (min)", float(np.min(ft)) * 1e3, "ms", "<= 1 ms"))
        rows.append((f"[{b}] forward over T=1000 (median)", float(np.median(ft)) * 1e3, "ms", ""))
        rows.append((f"[{b}] forward first call", first, "s", "<= 2 s"))
    m1.backend = "auto"

    # --- control tick: both models --------------------------------------------------------
    import gc

    from hsmmgmr.models import OnlineRegressorGroup

    r1 = m1.online_regressor(qdims, odims)
    r2 = m2.online_regressor(qdims, odims)
    grp = OnlineRegressorGroup(
        [m1.online_regressor(qdims, odims), m2.online_regressor(qdims, odims)]
    )
    q = demos1[1][:, :7]
    n_rep = 1 if args.quick else 3

    def ticks(step, reset, n=None):
        """Latencies of ``step(q[t])`` (or ``step(t)`` for ``t < n``), us."""
        lat, cpu = [], []
        gc.collect()
        gc.disable()  # a control loop would not let the cyclic GC run inside a tick either
        try:
            for _ in range(n_rep):
                reset()
                for t in range(q.shape[0] if n is None else n):
                    x = q[t] if n is None else t
                    c0 = time.process_time()
                    t0 = time.perf_counter()
                    step(x)
                    lat.append(time.perf_counter() - t0)
                    cpu.append(time.process_time() - c0)
        finally:
            gc.enable()
        return np.array(lat) * 1e6, np.array(cpu) * 1e6

    lat, _ = ticks(lambda x: (r1.step(x), r2.step(x)), lambda: (r1.reset(), r2.reset()))
    rows.append(("tick, 2 x OnlineRegressor (median)", float(np.median(lat)), "us", ""))
    rows.append(("tick, 2 x OnlineRegressor (p99)", float(np.percentile(lat, 99)), "us", ""))
    lat, cpu = ticks(grp.step, grp.reset)
    rows.append(("tick, OnlineRegressorGroup of both (median)", float(np.median(lat)), "us", ""))
    rows.append(
        ("tick, OnlineRegressorGroup (p99 CPU time)", float(np.percentile(cpu, 99)), "us", "")
    )
    rows.append(
        (
            "tick, OnlineRegressorGroup of both (p99)",
            float(np.percentile(lat, 99)),
            "us",
            "<= 50 us",
        )
    )
    # the recursion alone (HSMMFilter.recursion), on each backend
    for b in backends:
        m1.backend = b
        f = m1.filter(qdims)
        lbs = [f.log_emissions(x) for x in q[: 1000 if b == "ffi" else 200]]
        lat, _ = ticks(
            lambda x, f=f, lbs=lbs: f.recursion.step(lbs[x]), f.recursion.reset, n=len(lbs)
        )
        rows.append((f"[{b}] forward recursion step (median)", float(np.median(lat)), "us", ""))
    m1.backend = "auto"
    # the object the policies run (hsmmgmr.policies: the group plus its lost-filter handling)
    from hsmmgmr.policies import OnlineGMRGroup

    pg = OnlineGMRGroup([m1.online_regressor(qdims, odims), m2.online_regressor(qdims, odims)])
    lat, _ = ticks(pg.step, pg.reset)
    rows.append(("tick, policies.OnlineGMRGroup (median)", float(np.median(lat)), "us", ""))
    rows.append(
        ("tick, policies.OnlineGMRGroup (p99)", float(np.percentile(lat, 99)), "us", "<= 50 us")
    )

    # --- the policy's whole control tick, both reproductions (a 7-joint skill, K = 15 / 20) --
    # Skill.fit_arrays on the same workload (100 Hz), then ImpedancePolicy called once per
    # dt_ (each call one tick: the filters, and for lqt the prediction and the Riccati plan)
    import warnings

    from hsmmgmr.policies import HSMMStiffness, ImpedancePolicy
    from hsmmgmr.skill import Skill

    # every other sample: 500 samples at 100 Hz, the button study's 5 s demonstrations
    dt_s = 0.01
    half1, half2 = [z[::2] for z in demos1], [z[::2] for z in demos2]
    times = [dt_s * np.arange(z.shape[0]) for z in half1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # EM iteration limits of the quick run
        sk = Skill(
            n_states_motion=K,
            n_states_stiffness=K_STIFFNESS,
            n_iter=30 if args.quick else 100,
            trim_rest=None,
            var_floor=None,
        ).fit_arrays(times, [z[:, :7] for z in half1], [z[:, 7:] for z in half2])
    zero = np.zeros(7)
    qh = half1[1][:, :7]
    for repro in ("gmr", "lqt"):
        pol = ImpedancePolicy(sk, HSMMStiffness(sk), reproduction=repro, stop_at_end=False)
        lat, _ = ticks(lambda t, pol=pol: pol(qh[t], zero, t * sk.dt_), pol.reset, n=len(qh))
        if repro == "lqt":
            tr = pol._tracker
            note = f"H={tr.horizon}, {'compiled' if tr.compiled else 'numpy'} Riccati"
        else:
            note = ""
        rows.append((f"policy tick, {repro} (median) {note}", float(np.median(lat)), "us", ""))
        goal = "<= 1000 us" if repro == "lqt" else ""
        rows.append((f"policy tick, {repro} (p99)", float(np.percentile(lat, 99)), "us", goal))

    if args.long:
        env = dict(os.environ)
        res = subprocess.run(
            [sys.executable, "-m", "benchmarks.hsmm", "--long-child"],
            capture_output=True,
            text=True,
            env=env,
            check=True,
        )
        info = json.loads(res.stdout.strip().splitlines()[-1])
        rows.append(
            (
                f"T=100000 fit, d_max=167, {info['n_iter']} iterations",
                info["fit_s"],
                "s",
                "",
            )
        )
        rows.append(
            ("T=100000 fit: peak RSS of the process", info["peak_rss_mb"], "MB", "< 2048 MB")
        )

    _print(rows, K, d_max)
    return 0


if __name__ == "__main__":
    sys.exit(main())
