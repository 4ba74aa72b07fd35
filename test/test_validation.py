import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.validation import check_positive, check_vector


def test_check_vector_accepts_and_converts():
    out = check_vector("q", [1, 2, 3], 3)
    assert out.dtype == float and out.tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize(
    "value, words",
    [([1, 2], "expected 3 values"), ([1, np.nan, 2], "NaN"), (["a", "b", "c"], "numeric"), ([1, np.inf, 0], "inf")],
)
def test_check_vector_rejects(value, words):
    with pytest.raises(InvalidInputError, match=words) as err:
        check_vector("goal", value, 3)
    assert err.value.field == "goal"


def test_check_positive():
    assert check_positive("sigma", "0.5") == 0.5
    assert check_positive("eps", 0, allow_zero=True) == 0.0
    for bad in (0, -1, float("nan"), float("inf"), True, "x", None):
        with pytest.raises(InvalidInputError) as err:
            check_positive("sigma", bad)
        assert err.value.field == "sigma"
