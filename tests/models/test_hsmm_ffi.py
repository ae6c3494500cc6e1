"""The compiled HSMM kernel (csrc/hsmm_kernel.cc, XLA FFI) against the pure-JAX kernels.

Every comparison uses the same inputs on both backends and asks for agreement to 1e-12
relative: ``|ffi - jax| <= 1e-12 (|jax| + max |jax|)`` elementwise (max-norm relative for the
posteriors, whose entries near 0 carry the rounding of the entries of size 1). Cases: random
problems (d_max = 1, d_max below/above the block size, d_max above T, K = 15 with d_max = 167
as in the standard workload), the brute-force oracle cases of test_hsmm.py (also checked
against the oracles themselves), and the 2Dletters handwriting recordings at fitted
parameters. EM with the extension is monotone and follows the JAX trajectory.

The extension is required here: a checkout whose build silently failed must not pass by
skipping. ``HSMMGMR_DISABLE_FFI=1`` (the pure-JAX fallback, also exercised below in a
subprocess) or ``HSMMGMR_NO_EXTENSION=1`` (nothing built) is the only way to skip these tests
(tests/_kernels.py).
"""

from __future__ import annotations

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from benchmarks.letters import DATA, load_letter
from hsmmgmr.models import HSMM, HSMMParams, _ffi
from hsmmgmr.models import _hsmm_filter as filt
from hsmmgmr.models import _hsmm_ops as ops
from hsmmgmr.models._jax import x64
from tests import _kernels
from tests.models._ref_hsmm import (
    brute_force_filtered,
    brute_force_loglik,
    forward_scan,
    naive_posteriors,
    random_params,
    random_sampling_model,
)

RTOL = 1e-12


@pytest.fixture
def ffi_built():
    """Skip under HSMMGMR_DISABLE_FFI=1 (or HSMMGMR_NO_EXTENSION=1), else fail when the
    extension does not load (tests/_kernels.py)."""
    _kernels.require("hsmm")


def assert_rel(got, ref, what: str, rtol: float = RTOL):
    got, ref = np.asarray(got), np.asarray(ref)
    assert got.shape == ref.shape, what
    fin = np.isfinite(ref)
    np.testing.assert_array_equal(np.isfinite(got), fin, err_msg=what)
    if fin.any():
        scale = float(np.max(np.abs(ref[fin])))
        np.testing.assert_allclose(got[fin], ref[fin], rtol=rtol, atol=rtol * scale, err_msg=what)


def _padded(rng, lengths, D, d_max):
    B = ops.block_size(d_max)
    T = -(-max(lengths) // B) * B
    Z = rng.normal(0, 1.2, (len(lengths), T, D))
    return Z, np.asarray(lengths, dtype=np.int32)


def _jparams(par) -> HSMMParams:
    return HSMMParams(*(jnp.asarray(np.asarray(a, dtype=np.float64)) for a in par))


def _compare_estep(par, Z, L, d_max, what):
    with x64():
        p = _jparams(par)
        Zj, Lj = jnp.asarray(Z), jnp.asarray(L)
        ref = ops.estep(p, Zj, Lj, d_max=d_max, backend="jax")
        got = ops.estep(p, Zj, Lj, d_max=d_max, backend="ffi")
        ll_ref = ops.loglik(p, Zj, Lj, d_max=d_max, backend="jax")
        ll_got = ops.loglik(p, Zj, Lj, d_max=d_max, backend="ffi")
    for name, g, r in zip(("logL", "gamma", "init", "xi", "dur"), got, ref, strict=True):
        assert_rel(g, r, f"{what}: {name}")
    assert_rel(ll_got, ll_ref, f"{what}: loglik")
    assert_rel(ll_got, got[0], f"{what}: loglik vs estep logL")
    return got


def _compare_forward(par, X, length, d_max, what):
    with x64():
        p = _jparams(par)
        Xj = jnp.asarray(X)
        h = [filt.forward_h(*p, Xj, d_max=d_max, backend=b) for b in ("jax", "ffi")]
        e = [filt.end_state_prob(*p, Xj, length, d_max=d_max, backend=b) for b in ("jax", "ffi")]
    assert_rel(h[1], h[0], f"{what}: forward_h")
    assert_rel(e[1], e[0], f"{what}: end_state_prob")


RANDOM = [  # (K, D, d_max, lengths, forward too)
    (2, 1, 1, [16, 9], True),
    (4, 3, 12, [60, 47], True),
    (6, 3, 40, [96, 70, 64, 41], False),
    (5, 2, 70, [50, 20], True),
    (15, 4, 167, [300, 257], True),
]


@pytest.mark.parametrize("K,D,d_max,lengths,fwd", RANDOM)
def test_random_problems_equal_jax(K, D, d_max, lengths, fwd, ffi_built):
    rng = np.random.default_rng(100 + K * d_max)
    for draw in range(2):
        par = list(random_params(rng, K, D, d_max))
        if draw:  # wide durations: many segments run to d_max
            par[2] = rng.uniform(0.3, 1.2, K) * d_max
            par[3] = rng.uniform(1.0, 3.0, K) * d_max
        Z, L = _padded(rng, lengths, D, d_max)
        _compare_estep(par, Z, L, d_max, f"K={K} d_max={d_max} draw {draw}")
        if fwd:
            _compare_forward(par, Z[0], int(L[0]), d_max, f"K={K} d_max={d_max} draw {draw}")


def test_forward_equals_per_step_reference(ffi_built):
    """The compiled forward against the per-step lax.scan recursion (tests/_ref_hsmm.py)."""
    rng = np.random.default_rng(11)
    K, D, d_max, T = 4, 3, 50, 200
    pi, A, _, _, means, covs = random_params(rng, K, D, d_max)
    par = (pi, A, rng.uniform(5, 45, K), rng.uniform(2, 80, K), means, covs)
    x = rng.normal(0, 1, (T, D))
    with x64():
        p = _jparams(par)
        tab = ops.make_tables(p, d_max)
        lb = ops.gaussian_logpdf(jnp.asarray(x), p.means, p.covs)
        ref = forward_scan(tab, lb)
        got = _ffi.forward(lb[None], tab.init, tab.trans, tab.hazard, tab.cont)
    for name, g, r in zip(("alpha", "ell", "occ"), got, ref, strict=True):
        assert_rel(np.asarray(g)[0], r, name)


def test_segments_far_beyond_their_likely_durations(ffi_built):
    """Data that keep the chain in one state for ~3x its mean duration with a narrow duration
    pmf: the survival S(d) of that state falls below the range of a double long before the
    segment ends (and the other states' emissions are tens of thousands of nats worse, so the
    scaled emissions underflow to 0). The compiled forward splits such duration tables into
    chunks and folds underflowing scales into its ring buffers; its outputs (likelihoods,
    filtered states, end-state probabilities) must still equal the JAX kernels and the per-step
    reference. The posteriors of this case are not compared: both backends lose them alike
    (rows of gamma that sum to 0 around the forced segment end)."""
    K, D, d_max, T = 3, 2, 140, 192
    pi = np.array([1.0, 0.0, 0.0])
    A = np.array([[0.0, 0.5, 0.5], [0.5, 0.0, 0.5], [0.5, 0.5, 0.0]])
    means = np.array([[0.0, 0.0], [40.0, 0.0], [0.0, 40.0]])
    covs = np.stack([0.2 * np.eye(D)] * K)
    par = (pi, A, np.array([30.0, 20.0, 20.0]), np.array([4.0, 3.0, 3.0]), means, covs)
    rng = np.random.default_rng(7)
    Z = np.zeros((2, T, D))
    Z[0, :110] = means[0] + 0.3 * rng.normal(size=(110, D))  # ~3.7 x the mean duration
    Z[0, 110:] = means[1] + 0.3 * rng.normal(size=(T - 110, D))
    Z[1] = means[0] + 0.3 * rng.normal(size=(T, D))  # never leaves state 0's region
    L = np.array([T, 170], dtype=np.int32)
    with x64():
        tab = ops.make_tables(_jparams(par), d_max)
        assert float(jnp.min(tab.pmf[:, 0])) == 0.0  # the survival does underflow
    with x64():
        p, Zj, Lj = _jparams(par), jnp.asarray(Z), jnp.asarray(L)
        ll = [ops.loglik(p, Zj, Lj, d_max=d_max, backend=b) for b in ("jax", "ffi")]
        est = ops.estep(p, Zj, Lj, d_max=d_max, backend="ffi")
    assert np.all(np.isfinite(np.asarray(ll[0])))
    assert_rel(ll[1], ll[0], "long segments: loglik")
    assert_rel(est[0], ll[0], "long segments: estep logL")
    _compare_forward(par, Z[0], T, d_max, "long segments")
    _compare_forward(par, Z[1], 170, d_max, "long segments, one state")
    with x64():
        p = _jparams(par)
        lb = ops.gaussian_logpdf(jnp.asarray(Z[0]), p.means, p.covs)
        ref = forward_scan(tab, lb)
        got = _ffi.forward(lb[None], tab.init, tab.trans, tab.hazard, tab.cont)
    for name, g, r in zip(("alpha", "ell", "occ"), got, ref, strict=True):
        assert_rel(np.asarray(g)[0], r, f"long segments: {name}")


CONFIGS = [(1, 1, 3), (2, 1, 2), (2, 2, 4), (3, 2, 3), (3, 1, 5)]  # as test_hsmm.py


def _oracle_params(rng, K, D, d_max):
    if K == 1:
        _, _, mu, var, me, co = random_params(rng, 2, D, d_max)
        return np.ones(1), np.zeros((1, 1)), mu[:1], var[:1], me[:1], co[:1]
    return random_params(rng, K, D, d_max)


@pytest.mark.parametrize("K,D,d_max", CONFIGS)
def test_brute_force_cases(K, D, d_max, ffi_built):
    """Short sequences (all segmentations enumerable): extension = JAX to 1e-12, and both =
    the brute-force likelihood, the naive forward-backward and the brute-force filter."""
    rng = np.random.default_rng(K * 10 + d_max)
    par = _oracle_params(rng, K, D, d_max)
    lengths = [T for T in (1, 2, 3, 5, 6) if K > 1 or T <= d_max]
    Z, L = _padded(rng, lengths, D, d_max)
    logL, gamma, init, xi, dur = (np.asarray(a) for a in _compare_estep(par, Z, L, d_max, "bf"))
    tot = [np.zeros(K), np.zeros((K, K)), np.zeros((d_max, K))]
    for m, T in enumerate(lengths):
        x = Z[m, :T]
        assert logL[m] == pytest.approx(brute_force_loglik(x, *par, d_max), rel=1e-12)
        rl, rg, ri, rx, rd = naive_posteriors(x, *par, d_max)
        np.testing.assert_allclose(gamma[m, :T], rg, atol=1e-12)
        assert np.all(gamma[m, T:] == 0.0)
        for acc, r in zip(tot, (ri, rx, rd), strict=True):
            acc += r
    np.testing.assert_allclose(init, tot[0], atol=1e-12)
    np.testing.assert_allclose(xi, tot[1], atol=1e-12)
    d = np.arange(1, d_max + 1)[:, None]
    mom = np.stack([tot[2].sum(0), (d * tot[2]).sum(0), (d * d * tot[2]).sum(0)])
    np.testing.assert_allclose(dur, mom, rtol=1e-11, atol=1e-12)
    T = max(t for t in lengths)
    _compare_forward(par, Z[-1], T, d_max, "bf")
    with x64():
        h = np.asarray(
            filt.forward_h(*_jparams(par), jnp.asarray(Z[-1]), d_max=d_max, backend="ffi")
        )
    np.testing.assert_allclose(h[:T], brute_force_filtered(Z[-1, :T], *par, d_max), atol=1e-12)


needs_letters = pytest.mark.skipif(
    not all((DATA / f"{L}.mat").exists() for L in "CS"), reason="2Dletters data not available"
)


@pytest.fixture(scope="module")
def letter_models():
    """HSMM(8, d_max=63) fitted on all demos of two letters (the letters protocol's model)."""
    out = {}
    for name in "CS":
        demos = load_letter(name)
        m = HSMM(n_states=8, max_duration=63, seed=0).fit(demos, n_iter=10, tol=0.0)
        out[name] = (demos, m)
    return out


def _pad_demos(demos, d_max):
    B = ops.block_size(d_max)
    T = -(-max(len(z) for z in demos) // B) * B
    Z = np.zeros((len(demos), T, demos[0].shape[1]))
    for k, z in enumerate(demos):
        Z[k, : len(z)] = z
    return Z, np.array([len(z) for z in demos], dtype=np.int32)


@needs_letters
@pytest.mark.filterwarnings("ignore::hsmmgmr.exceptions.ConvergenceWarning")
@pytest.mark.parametrize("name", list("CS"))
def test_handwriting_equal_jax(letter_models, name, ffi_built):
    demos, m = letter_models[name]
    Z, L = _pad_demos(demos, m.max_duration_)
    _compare_estep(m.params_, Z, L, m.max_duration_, f"letter {name}")
    p = m.params_
    marg = (p.init, p.trans, p.dur_mean, p.dur_var, p.means[:, :2], p.covs[:, :2, :2])
    X = np.zeros((Z.shape[1], 2))
    X[: L[-1]] = demos[-1][:, :2]
    _compare_forward(marg, X, int(L[-1]), m.max_duration_, f"letter {name} positions")


@needs_letters
@pytest.mark.filterwarnings("ignore::hsmmgmr.exceptions.ConvergenceWarning")
def test_em_with_extension_is_monotone_and_follows_jax(ffi_built):
    """20 EM iterations from the same start with each backend on letter S: the extension's
    log-likelihoods never decrease and stay on the JAX trajectory."""
    demos = load_letter("S")
    d_max = 63
    start = HSMM(n_states=8, max_duration=d_max, seed=0).fit(demos, n_iter=1).params_
    Z, L = _pad_demos(demos, d_max)
    reg = np.full(Z.shape[-1], 1e-6)
    hist = {}
    with x64():
        Zj, Lj, Rj, V = jnp.asarray(Z), jnp.asarray(L), jnp.asarray(reg), jnp.asarray(1.0)
        for b in ("jax", "ffi"):
            p, h = _jparams(start), []
            for _ in range(20):
                p, ll = ops.em_step(p, Zj, Lj, Rj, V, d_max=d_max, backend=b)
                h.append(float(np.sum(np.asarray(ll))))
            hist[b] = np.array(h)
    h = hist["ffi"]
    assert np.all(np.diff(h) >= -1e-10 * np.abs(h[1:]))
    assert h[-1] > h[0] + 1.0
    np.testing.assert_allclose(h, hist["jax"], rtol=1e-10)


def test_vmap_over_batches_and_parameters(ffi_built):
    """jax.vmap of the custom calls (vmap_method="broadcast_all") = one call per element,
    over stacked data with shared tables and over stacked parameters."""
    rng = np.random.default_rng(5)
    K, D, d_max = 3, 2, 9
    pars = [random_params(rng, K, D, d_max) for _ in range(3)]
    Z, L = _padded(rng, [27, 19], D, d_max)
    Zs = np.stack([Z, Z[:, ::-1], 0.5 * Z])
    with x64():
        ps = [_jparams(a) for a in pars]
        stacked = HSMMParams(*(jnp.stack(c) for c in zip(*ps, strict=True)))
        Zj, Lj = jnp.asarray(Z), jnp.asarray(L)

        def ll(p, z):
            return ops.loglik(p, z, Lj, d_max=d_max, backend="ffi")

        over_params = jax.vmap(ll, in_axes=(0, None))(stacked, Zj)
        over_data = jax.vmap(ll, in_axes=(None, 0))(ps[0], jnp.asarray(Zs))
        est = jax.vmap(lambda p: ops.estep(p, Zj, Lj, d_max=d_max, backend="ffi"))(stacked)
        one_p = [ll(p, Zj) for p in ps]
        one_z = [ll(ps[0], jnp.asarray(z)) for z in Zs]
        one_e = [ops.estep(p, Zj, Lj, d_max=d_max, backend="ffi") for p in ps]
    np.testing.assert_allclose(np.asarray(over_params), np.asarray(one_p), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(over_data), np.asarray(one_z), rtol=1e-14)
    for k in range(3):
        for g, r in zip(est, one_e[k], strict=True):
            np.testing.assert_allclose(np.asarray(g)[k], np.asarray(r), rtol=1e-13, atol=1e-300)


@pytest.fixture
def threads_restored():
    before = _ffi.get_num_threads()
    yield
    _ffi.set_num_threads(before)


def test_threads_give_the_same_bits(ffi_built, threads_restored):
    """set_num_threads splits a batch call's demonstrations over threads: the E-step and the
    log-likelihood (also vmapped) are the same bits for 1, 2 and 3 threads (5 demonstrations
    of different lengths: uneven blocks), and so is a whole fit; bad counts are refused."""
    rng = np.random.default_rng(8)
    K, D, d_max = 6, 3, 40
    par = random_params(rng, K, D, d_max)
    Z, L = _padded(rng, [96, 70, 64, 41, 80], D, d_max)
    demos = random_sampling_model(rng, 4, 2, 30, (5, 15), (2, 20)).sample(5, rng=3, length=90)[0]
    outs, fits = {}, {}
    for n in (1, 2, 3):
        _ffi.set_num_threads(n)
        assert _ffi.get_num_threads() == n and _ffi.kernel().get_threads() == n
        with x64():
            p, Zj, Lj = _jparams(par), jnp.asarray(Z), jnp.asarray(L)
            est = ops.estep(p, Zj, Lj, d_max=d_max, backend="ffi")
            over = jax.vmap(lambda z, p=p, Lj=Lj: ops.loglik(p, z, Lj, d_max=d_max, backend="ffi"))
            outs[n] = [np.asarray(a) for a in est] + [np.asarray(over(jnp.stack([Zj, 0.5 * Zj])))]
        fits[n] = HSMM(n_states=4, max_duration=30, backend="ffi").fit(demos, n_iter=8).params_
    for n in (2, 3):
        for a, b in zip(outs[1], outs[n], strict=True):
            np.testing.assert_array_equal(a, b)
        for a, b in zip(fits[1], fits[n], strict=True):
            np.testing.assert_array_equal(a, b)
    for bad in (0, -2, 1.5, "2", True):
        with pytest.raises(ValueError, match="positive integer"):
            _ffi.set_num_threads(bad)
    assert _ffi.get_num_threads() == 3  # unchanged by the refused calls


def test_threads_from_the_environment():
    """HSMMGMR_NUM_THREADS sets the count at the first use; a bad value is a ValueError that
    names the variable, at every use."""
    code = """
from hsmmgmr.models import _ffi
try:
    print(_ffi.available(), _ffi.get_num_threads(), _ffi.kernel().get_threads())
except ValueError as exc:
    print("ValueError", exc)
"""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    outs = []
    for value in ("2", "two"):
        env = dict(os.environ, HSMMGMR_NUM_THREADS=value, JAX_PLATFORMS="cpu")
        env.pop("HSMMGMR_DISABLE_FFI", None)
        res = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=root
        )
        assert res.returncode == 0, res.stderr
        outs.append(res.stdout.strip())
    if not _kernels.excused("hsmm"):  # the subprocess loads the kernel: its threads are 2
        assert outs[0] == "True 2 2"
    assert outs[1].startswith("ValueError HSMMGMR_NUM_THREADS='two'")


def test_wrappers_refuse_float32(ffi_built):
    lb = jnp.zeros((1, 4, 2), dtype=jnp.float32)
    t = jnp.ones((2,), dtype=jnp.float32)
    with pytest.raises(TypeError, match="float64"):
        _ffi.forward(lb, t, jnp.ones((2, 2)), jnp.ones((3, 2)), jnp.ones((2, 2)))


def test_backend_names_and_status_line():
    assert ops.resolve_backend("jax") == "jax"
    assert ops.resolve_backend("auto") == ("ffi" if _ffi.available() else "jax")
    with pytest.raises(ValueError, match="backend"):
        ops.resolve_backend("cuda")
    line = _ffi.status()
    assert "\n" not in line
    assert line.startswith(f"hsmmgmr HSMM backend: {ops.resolve_backend('auto')} ")


def test_fallback_without_extension_runs_pure_jax():
    """With HSMMGMR_DISABLE_FFI=1 (as a build without compiler): "auto" is "jax", the status
    line says why, backend="ffi" raises RuntimeError naming the cause, and the JAX kernels run
    and give the brute-force likelihood."""
    rng = np.random.default_rng(2)
    par = random_params(rng, 2, 1, 3)
    x = rng.normal(0, 1, (4, 1))
    ref = brute_force_loglik(x, *par, 3)
    code = f"""
import numpy as np, jax.numpy as jnp
from hsmmgmr.models import _ffi, _hsmm_ops as ops
from hsmmgmr.models._jax import x64
from hsmmgmr.models.params import HSMMParams
print(ops.resolve_backend("auto"))
print(_ffi.status())
par = [np.array(a) for a in {[a.tolist() for a in par]!r}]
Z = np.zeros((1, 3 * 2, 1)); Z[0, :4] = np.array({x.tolist()!r})
with x64():
    p = HSMMParams(*(jnp.asarray(a) for a in par))
    print(repr(float(ops.loglik(p, jnp.asarray(Z), jnp.array([4]), d_max=3)[0])))
    try:
        ops.loglik(p, jnp.asarray(Z), jnp.array([4]), d_max=3, backend="ffi")
    except RuntimeError as exc:
        print("RuntimeError", exc)
"""
    env = dict(os.environ, HSMMGMR_DISABLE_FFI="1", JAX_PLATFORMS="cpu")
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=root
    )
    assert res.returncode == 0, res.stderr
    out = res.stdout.strip().splitlines()
    assert out[0] == "jax"
    assert out[1].startswith("hsmmgmr HSMM backend: jax") and "HSMMGMR_DISABLE_FFI" in out[1]
    assert float(out[2]) == pytest.approx(ref, rel=1e-12)
    assert out[3].startswith("RuntimeError") and "HSMMGMR_DISABLE_FFI" in out[3]


@pytest.mark.parametrize("scale", [1.0, 40.0], ids=["plain", "sharp"])
def test_online_steps_are_the_batch_pass_bit_for_bit(ffi_built, scale):
    """The online filter's step (a Python call per row) and its whole-sequence run are the
    batch custom call's ForwardStep in the same floating-point mode (subnormals flushed, as
    XLA runs custom calls): the occupancies are the same bits. ``sharp`` scales the
    log-densities so that ring entries decay through the subnormal range."""
    from hsmmgmr.models.online import ForwardRecursion

    m = random_sampling_model(np.random.default_rng(31), 6, 3, 40, (5, 30), (4, 40))
    par = m.params_
    x = m.sample(1, rng=2, length=300)[0][0]
    tab = m.tables()
    with x64():
        lb = np.asarray(ops.gaussian_logpdf(jnp.asarray(x), jnp.asarray(par.means),
                                            jnp.asarray(par.covs))) * scale  # fmt: skip
        tj = [jnp.asarray(a) for a in tab]
        _, _, occ = _ffi.forward(jnp.asarray(lb[None]), tj[0], tj[1], tj[3], tj[4])
    occ = np.asarray(occ)[0]
    keep = occ.sum(1) > 0
    # the kernel's normalisation: a sum over the states in order, then one division each
    ref = occ[keep] / np.add.accumulate(occ[keep], axis=1)[:, -1:]
    rec = ForwardRecursion(tab, "ffi")
    h, n = rec.run(lb)
    assert n == keep.sum() and keep[:n].all()
    np.testing.assert_array_equal(h[:n], ref[:n])
    rec.reset()
    steps = np.array([rec.step(row)[0] for row in lb[:n]])
    np.testing.assert_array_equal(steps, ref[:n])
