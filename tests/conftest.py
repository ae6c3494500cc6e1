"""Fixtures shared by the test packages."""

import pytest

from tests import _kernels


@pytest.fixture
def hsmm_kernel():
    """The compiled HSMM kernel: skip under its switch, else fail when it is missing."""
    _kernels.require("hsmm")


@pytest.fixture
def dtw_kernel():
    """The compiled DTW: skip under HSMMGMR_NO_EXTENSION, else fail when it is missing."""
    _kernels.require("dtw")


@pytest.fixture
def loop_kernel():
    """The compiled control loop: skip under its switch, else fail when it is missing."""
    _kernels.require("loop")
