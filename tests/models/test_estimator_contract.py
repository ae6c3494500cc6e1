"""One estimator contract for HSMM, GMM and DMP: settings in __init__ (fit overrides),
NotFittedError, converged_/n_iter_ with one convergence rule, ConvergenceWarning, progress,
backend; the shared Gaussian helpers; the online seam's module and public fields."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from hsmmgmr.exceptions import ConvergenceWarning, NotFittedError
from hsmmgmr.models import GMM, HSMM, HSMMParams
from hsmmgmr.models import _gaussian as G
from hsmmgmr.models.dmp import DMP


def _demos(n=3, T=40, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, T)
    return [
        np.c_[np.sin(3 * t), np.cos(2 * t)] + 0.05 * rng.standard_normal((T, 2)) for _ in range(n)
    ]


def _rel(h):
    h = np.asarray(h)
    return np.abs(np.diff(h)) / np.abs(h[:-1])


# ------------------------------------------------------------------------------------------
# settings, overrides, convergence rule, warning
# ------------------------------------------------------------------------------------------
def test_hsmm_settings_in_init_and_fit_overrides():
    demos = _demos()
    with pytest.warns(ConvergenceWarning):
        a = HSMM(3, n_iter=3, tol=0.0).fit(demos)
    assert a.n_iter_ == 3 and not a.converged_
    with pytest.warns(ConvergenceWarning):
        b = HSMM(3, n_iter=50, tol=1e-3).fit(demos, 2, 0.0)  # published positional contract
    assert b.n_iter_ == 2 and (b.n_iter, b.tol) == (50, 1e-3)
    with pytest.raises(ValueError, match="n_iter"):
        HSMM(3, n_iter=0)
    with pytest.raises(ValueError, match="tol"):
        HSMM(3).fit(demos, tol=-1.0)


@pytest.mark.parametrize("kind", ["hsmm", "gmm"])
def test_same_relative_rule_stops_both_models(kind):
    """EM stops at the first iteration whose relative change of the log-likelihood is <= tol,
    not before, in HSMM and GMM alike."""
    demos = _demos()
    tol = 1e-4
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        if kind == "hsmm":
            m = HSMM(3, tol=tol).fit(demos)
        else:
            m = GMM(3, tol=tol).fit(np.concatenate(demos))
    r = _rel(m.log_likelihood_history_)
    assert m.converged_ and m.n_iter_ == len(m.log_likelihood_history_)
    assert r[-1] <= tol and np.all(r[:-1] > tol)


@pytest.mark.parametrize("kind", ["hsmm", "gmm"])
def test_convergence_warning_names_n_iter_and_tol(kind):
    demos = _demos()
    with pytest.warns(ConvergenceWarning, match=r"n_iter=2.*tol=1e-12.*Increase n_iter") as rec:
        if kind == "hsmm":
            m = HSMM(3).fit(demos, n_iter=2, tol=1e-12)
        else:
            m = GMM(3, n_iter=2, tol=1e-12).fit(np.concatenate(demos))
    assert len(rec) == 1 and rec[0].filename == __file__  # points at the caller's line
    assert not m.converged_ and m.n_iter_ == 2


def test_gmm_fit_overrides():
    X = np.concatenate(_demos())
    with pytest.warns(ConvergenceWarning):
        g = GMM(2, n_iter=100).fit(X, n_iter=4, tol=0.0)
    assert g.n_iter_ == 4 and g.n_iter == 100


def test_not_fitted_error_everywhere():
    for call in (
        lambda: HSMM(3).forward(np.zeros((4, 2)), [0]),
        lambda: HSMM(3).decode(np.zeros((4, 2))),
        lambda: HSMM(3).save("x.npz"),
        lambda: GMM(2).predict(np.zeros(3), [0], [1]),
        lambda: GMM(2).score(np.zeros((3, 2))),
        lambda: DMP().rollout(),
    ):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()
    assert issubclass(NotFittedError, ValueError)


def test_dmp_reports_its_closed_form_fit():
    t = np.linspace(0, 1, 50)
    d = DMP().fit(t, np.sin(t))
    assert d.converged_ and d.n_iter_ == 1


# ------------------------------------------------------------------------------------------
# progress
# ------------------------------------------------------------------------------------------
def test_silent_by_default(capsys):
    HSMM(3, tol=1e-3).fit(_demos())
    GMM(2, tol=1e-3).fit(np.concatenate(_demos()))
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


def test_verbose_one_line_per_model_when_not_a_terminal(capsys):
    HSMM(3, tol=1e-3, verbose=True).fit(_demos())  # pytest's stderr is not a terminal
    GMM(2, tol=1e-3).fit(np.concatenate(_demos()), verbose=True)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2
    assert err[0].startswith("HSMM K=3: ") and "log-likelihood" in err[0]
    assert "relative change" in err[0] and "converged" in err[0]
    assert err[1].startswith("GMM K=2: ")


def test_progress_callable_and_bar(capsys):
    lines = []
    m = HSMM(3, tol=1e-3, verbose=True, progress=lines.append).fit(_demos())
    assert len(lines) == 1 and f"{m.n_iter_} EM iterations" in lines[0]
    assert capsys.readouterr().err == ""
    HSMM(3, tol=1e-3, verbose=True, progress="bar").fit(_demos())
    err = capsys.readouterr().err
    assert "HSMM K=3" in err and "loglik=" in err and "rel=" in err
    with pytest.raises(ValueError, match="progress"):
        HSMM(3, progress="tqdm")


# ------------------------------------------------------------------------------------------
# backend
# ------------------------------------------------------------------------------------------
def test_backend_is_stored_resolved_per_call_and_passed_to_the_kernels(monkeypatch):
    from hsmmgmr.models import hsmm as hsmm_mod

    seen = []
    real = hsmm_mod.ops.loglik

    def spy(*a, backend="jax", **k):
        seen.append(backend)
        return real(*a, backend="jax", **k)

    m = HSMM(3, backend="auto", tol=1e-3).fit(_demos())
    assert m.backend == "auto"
    monkeypatch.setattr(hsmm_mod.ops, "loglik", spy)
    monkeypatch.setattr(hsmm_mod.ops, "resolve_backend", lambda b: f"resolved-{b}")
    m.log_likelihood(_demos())
    assert seen == ["resolved-auto"]
    with pytest.raises(ValueError, match="backend"):
        HSMM(3, backend="gpu")


def test_save_load_keeps_backend_and_old_files_load_as_auto(tmp_path):
    m = HSMM(3, backend="jax", tol=1e-3, n_iter=7).fit(_demos())
    f = tmp_path / "m.npz"
    m.save(f)
    m2 = HSMM.load(f)
    assert (m2.backend, m2.n_iter, m2.tol) == ("jax", 7, 1e-3)
    with np.load(f) as z:
        old = {k: z[k] for k in z.files if k not in ("backend", "n_iter", "tol")}
    np.savez(tmp_path / "old.npz", **old)
    m3 = HSMM.load(tmp_path / "old.npz")
    assert m3.backend == "auto"
    for a, b in zip(m.params_, m3.params_, strict=True):
        np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------------------------------
# shared Gaussian helpers
# ------------------------------------------------------------------------------------------
def test_log_gaussians_agree_with_scipy():
    rng = np.random.default_rng(3)
    K, D = 4, 3
    means = rng.normal(size=(K, D))
    B = rng.normal(size=(K, D, D))
    covs = B @ np.swapaxes(B, 1, 2) + 0.2 * np.eye(D)
    X = rng.normal(size=(6, D))
    ref = np.array([multivariate_normal(means[k], covs[k]).logpdf(X) for k in range(K)]).T
    np.testing.assert_allclose(G.log_gaussian(X, means, covs), ref, rtol=1e-12)
    w = G.whiten(means, covs)
    for n in range(X.shape[0]):
        np.testing.assert_allclose(G.whitened_log_density(X[n], w), ref[n], rtol=1e-12)
    # members of different K (the button study's 15 and 20), each on its own centre
    w2 = G.whiten(means[:3] + 1.0, covs[:3])
    st = G.stack_whitened([w, w2])
    ref2 = G.log_gaussian(X, means[:3] + 1.0, covs[:3])
    assert st.const.shape == (K + 3,)
    for n in range(X.shape[0]):
        np.testing.assert_allclose(
            G.whitened_log_density(X[n], st), np.concatenate([ref[n], ref2[n]]), rtol=1e-12
        )


def test_ridge_is_relative_to_the_column_variance():
    X = np.c_[np.arange(10.0), 100.0 * np.arange(10.0), np.ones(10)]
    r = G.ridge(X, 1e-3)
    v = np.var(X, axis=0)
    np.testing.assert_allclose(r[:2], 1e-3 * v[:2])
    assert r[2] == pytest.approx(1e-3 * max(1.0, np.mean(v)))
    assert np.all(G.training_ridge(X, 0.0) > 0)


def test_kmeans_pp_separates_clusters():
    rng = np.random.default_rng(0)
    X = np.concatenate([rng.normal(c, 0.1, (30, 2)) for c in ([0, 0], [5, 5], [0, 5])])
    lab = G.kmeans_pp_labels(X, 3, np.random.default_rng(1))
    for b in range(3):
        assert np.unique(lab[30 * b : 30 * (b + 1)]).size == 1
    assert np.unique(lab).size == 3


# ------------------------------------------------------------------------------------------
# the online seam
# ------------------------------------------------------------------------------------------
def test_online_classes_are_importable_from_every_module_without_a_cycle():
    code = (
        "import hsmmgmr.models.online as o, hsmmgmr.models.hsmm as h, hsmmgmr.models as m;"
        "assert o.HSMMFilter is h.HSMMFilter is m.HSMMFilter;"
        "assert o.OnlineRegressorGroup is h.OnlineRegressorGroup is m.OnlineRegressorGroup;"
        "assert o.OnlineRegressor is h.OnlineRegressor and o.FilterLostError is h.FilterLostError"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_filter_public_fields_describe_the_model():
    rng = np.random.default_rng(0)
    K, D, dm = 3, 3, 6
    A = rng.random((K, K)) + 0.1
    np.fill_diagonal(A, 0)
    A /= A.sum(1, keepdims=True)
    p = HSMMParams(
        np.full(K, 1 / K),
        A,
        np.array([2.0, 3.0, 4.0]),
        np.ones(K),
        rng.normal(size=(K, D)),
        np.broadcast_to(np.eye(D), (K, D, D)).copy(),
    )
    m = HSMM.from_params(p, dm)
    f = m.filter([0, 2])
    tab = m.tables()
    np.testing.assert_array_equal(f.hazard, tab.hazard.T)
    np.testing.assert_array_equal(f.cont, tab.cont.T)
    np.testing.assert_array_equal(f.trans, p.trans)
    assert (f.n_states, f.n_inputs, f.n_dims) == (K, 2, D)
    np.testing.assert_array_equal(f.inputs(np.arange(3.0)), [0.0, 2.0])
    x = rng.normal(size=2)
    ref = [multivariate_normal(p.means[k, [0, 2]], np.eye(2)).logpdf(x) for k in range(K)]
    np.testing.assert_allclose(f.log_emissions(x), ref, rtol=1e-12)
    r = m.online_regressor([0], [1, 2])
    assert r.n_outputs == 2 and r.offsets.shape == (K, 2)
