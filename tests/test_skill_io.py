"""Skill files: version 2 stores each HSMM through HSMM.save; version-1 files still load."""

import io
from pathlib import Path

import numpy as np
import pytest

from hsmmgmr.models import HSMM
from hsmmgmr.skill import SKILL_VERSION, Skill

DATA = Path(__file__).resolve().parent / "data"


def test_version_1_file_loads_and_predicts_as_when_it_was_written(tmp_path):
    """skill_v1.npz was written by hsmmgmr at commit 10a925f (before the format change), with
    the predictions of that code in skill_v1_expected.npz."""
    exp = np.load(DATA / "skill_v1_expected.npz")
    sk = Skill.load(DATA / "skill_v1.npz")
    np.testing.assert_allclose(sk.regress_velocity(exp["q"]), exp["dq"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sk.regress_stiffness(exp["q"]), exp["k"], rtol=1e-12, atol=1e-12)
    # re-saved in the current version, it predicts the same and holds real HSMM files
    p = sk.save(tmp_path / "v2.npz")
    with np.load(p) as z:
        assert int(z["version"]) == SKILL_VERSION == 2
        m = HSMM.load(io.BytesIO(z["motion_hsmm"].tobytes()))
    np.testing.assert_array_equal(m.params_.means, sk.motion_model_.params_.means)
    sk2 = Skill.load(p)
    np.testing.assert_allclose(sk2.regress_velocity(exp["q"]), exp["dq"], rtol=1e-12, atol=1e-12)
    assert sk2.n_states_motion == 4 and sk2.n_iter == 10 and sk2.contracting == sk.contracting


def test_unknown_version_and_not_a_skill_are_named(tmp_path):
    with np.load(DATA / "skill_v1.npz") as z:
        d = {k: z[k] for k in z.files}
    d["version"] = np.asarray(99)
    np.savez(tmp_path / "v99.npz", **d)
    with pytest.raises(ValueError, match="version 99"):
        Skill.load(tmp_path / "v99.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(2))
    with pytest.raises(ValueError, match="not a saved hsmmgmr skill"):
        Skill.load(tmp_path / "other.npz")
