"""The compiled extensions in the tests: a missing kernel fails, it never skips silently.

setup.py builds three optional extensions, each with a fallback the package switches to on its
own: ``hsmmgmr.models._hsmm_kernel`` (the HSMM recursions; else the pure-JAX kernels),
``hsmmgmr._dtw`` (else numpy's DTW) and ``hsmmgmr.robots._impedance`` (else numpy's eq. (22)
and the Python 1 kHz loop). A checkout whose build failed quietly must not pass by skipping the
tests of the compiled paths, so a test of a compiled path runs whenever its kernel loads, and
when it does not the test FAILS, unless the run says that it goes without that kernel through
a switch the package documents:

* ``HSMMGMR_DISABLE_FFI=1`` (hsmmgmr/models/_ffi.py): the HSMM kernel is off at run time;
* ``HSMMGMR_DISABLE_LOOP=1`` (hsmmgmr/robots/_fastloop.py): the control loop is off;
* ``HSMMGMR_NO_EXTENSION=1`` (setup.py: nothing was built): all three, DTW included (DTW has no
  run-time switch of its own).

Then, and only then, those tests skip, naming the switch. ``tests/test_kernels.py`` asserts that
each kernel loads under the same rule; the fixtures ``hsmm_kernel``, ``dtw_kernel`` and
``loop_kernel`` of ``tests/conftest.py`` and the marks below apply it to single tests.
"""

from __future__ import annotations

import os

import pytest

#: kernel -> (module, the switches that excuse its absence)
KERNELS = {
    "hsmm": ("hsmmgmr.models._hsmm_kernel", ("HSMMGMR_DISABLE_FFI", "HSMMGMR_NO_EXTENSION")),
    "dtw": ("hsmmgmr._dtw", ("HSMMGMR_NO_EXTENSION",)),
    "loop": ("hsmmgmr.robots._impedance", ("HSMMGMR_DISABLE_LOOP", "HSMMGMR_NO_EXTENSION")),
}


def _set(name: str) -> bool:
    return os.environ.get(name, "") not in ("", "0")


def switch(kernel: str) -> str | None:
    """The documented switch that is set and excuses ``kernel``'s absence, else None."""
    return next((s for s in KERNELS[kernel][1] if _set(s)), None)


def status(kernel: str) -> tuple[bool, str]:
    """(whether ``kernel`` is in use, why not) as the package itself decides it."""
    if kernel == "hsmm":
        from hsmmgmr.models import _ffi

        return _ffi.available(), _ffi.reason()
    if kernel == "dtw":
        from hsmmgmr import metrics

        if metrics.backend() == "compiled":
            return True, ""
        try:
            __import__(KERNELS["dtw"][0])
        except ImportError as exc:
            return False, f"{KERNELS['dtw'][0]} does not load ({exc})"
        return False, "hsmmgmr.metrics runs its numpy DTW"
    if kernel == "loop":
        from hsmmgmr.robots import _fastloop

        return _fastloop.available(), _fastloop.status()
    raise KeyError(kernel)


def excused(kernel: str) -> bool:
    """True when ``kernel`` is not in use and a documented switch says the run goes without it
    (its tests then skip); False when it is in use or missing without excuse (they run, and
    fail where they need it)."""
    return not status(kernel)[0] and switch(kernel) is not None


def require(kernel: str) -> None:
    """Skip under the switch (:func:`excused`), fail when ``kernel`` is missing otherwise."""
    ok, why = status(kernel)
    if ok:
        return
    sw = switch(kernel)
    if sw is not None:
        pytest.skip(f"{sw} is set: the run goes without {KERNELS[kernel][0]}")
    pytest.fail(
        f"the compiled kernel {KERNELS[kernel][0]} is not in use: {why} (rebuild: pip install "
        f"-e .; or run without it: {' or '.join(s + '=1' for s in KERNELS[kernel][1])})",
        pytrace=False,
    )


def skip_if_excused(kernel: str) -> pytest.MarkDecorator:
    """A mark for parametrisations (``pytest.param(..., marks=...)``): skip only under the
    switch; a missing kernel without it lets the test run into the package's own error
    (``backend="ffi"`` raises RuntimeError naming the cause), i.e. fail."""
    return pytest.mark.skipif(
        excused(kernel),
        reason=f"{switch(kernel)} is set: the run goes without {KERNELS[kernel][0]}",
    )
