"""The shared argument checks (fiberlab.validate)."""

import numpy as np
import pytest

from fiberlab import validate


def test_positive_converts_and_refuses():
    assert validate.positive("x", np.float32(2.5)) == 2.5
    assert type(validate.positive("x", 3)) is float
    for bad in (0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match="x must be positive and finite"):
            validate.positive("x", bad)
    with pytest.raises(ValueError, match="x must be a number"):
        validate.positive("x", "three")


def test_integer_refuses_bools_floats_and_small_values():
    assert validate.integer("n", np.int64(4), 1) == 4
    for bad in (True, 2.0, 0):
        with pytest.raises(ValueError, match="n must be an integer >= 1"):
            validate.integer("n", bad, 1)


def test_float_array_refuses_nan_only():
    assert validate.float_array("a", [1, np.inf]).dtype == float
    with pytest.raises(ValueError, match="a contains NaN"):
        validate.float_array("a", [1.0, np.nan])


def test_spectrum_drops_zero_modes_and_refuses_bad_ones():
    q, z = validate.spectrum([[1.0, 2.0, 3.0]], [1.0, 0.0, 2.0])
    assert q.tolist() == [1.0, 3.0] and z.tolist() == [1.0, 2.0]
    for q_bad, z_bad, msg in [
        ([], [], "empty"),
        ([1.0, 2.0], [1.0], "differ in length"),
        ([0.0], [1.0], "positive and finite"),
        ([1.0], [-1.0], ">= 0"),
        ([1.0], [0.0], "identically zero"),
    ]:
        with pytest.raises(ValueError, match=msg):
            validate.spectrum(q_bad, z_bad)
