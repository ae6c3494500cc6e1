"""The three compiled extensions load (tests/_kernels.py: a failed build fails here).

Each test asks the package the way it decides itself (``_ffi.available()``,
``metrics.backend()``, ``_fastloop.available()``) and also imports the module, so that the
message names the import error. The only way past a missing kernel is the switch the package
documents for running without it (``HSMMGMR_DISABLE_FFI``, ``HSMMGMR_DISABLE_LOOP``,
``HSMMGMR_NO_EXTENSION``); under it the test checks that the package has indeed switched to
its fallback.
"""

import importlib

import pytest

from tests import _kernels


@pytest.mark.parametrize("kernel", list(_kernels.KERNELS))
def test_compiled_kernel_is_built_and_in_use(kernel):
    module = _kernels.KERNELS[kernel][0]
    ok, why = _kernels.status(kernel)
    if _kernels.switch(kernel) is not None and not ok:
        pytest.skip(f"{_kernels.switch(kernel)} is set: the run goes without {module} ({why})")
    try:
        importlib.import_module(module)
    except ImportError as exc:
        pytest.fail(f"{module} does not import ({exc}); rebuild: pip install -e .", pytrace=False)
    assert ok, f"{module} imports but the package does not use it: {why}"


def test_missing_kernels_fail_the_suite_unless_a_switch_says_otherwise(monkeypatch):
    """The rule itself: with a kernel reported missing, require() fails without a switch and
    skips with one; a kernel in use always runs."""
    for name in ("HSMMGMR_DISABLE_FFI", "HSMMGMR_DISABLE_LOOP", "HSMMGMR_NO_EXTENSION"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(_kernels, "status", lambda k: (False, "not built (simulated)"))
    for kernel in _kernels.KERNELS:
        assert not _kernels.excused(kernel)
        with pytest.raises(pytest.fail.Exception, match="not built"):
            _kernels.require(kernel)
    monkeypatch.setenv("HSMMGMR_DISABLE_FFI", "1")
    assert _kernels.excused("hsmm") and not _kernels.excused("dtw")
    with pytest.raises(pytest.skip.Exception, match="HSMMGMR_DISABLE_FFI"):
        _kernels.require("hsmm")
    with pytest.raises(pytest.fail.Exception):
        _kernels.require("loop")
    monkeypatch.setenv("HSMMGMR_NO_EXTENSION", "1")
    assert all(_kernels.excused(k) for k in _kernels.KERNELS)
    monkeypatch.setattr(_kernels, "status", lambda k: (True, ""))
    assert not any(_kernels.excused(k) for k in _kernels.KERNELS)
    for kernel in _kernels.KERNELS:
        _kernels.require(kernel)  # in use: runs, whatever the switches say
