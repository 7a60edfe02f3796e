"""gsfmu.formats: the text of numbers reads back to the same value; FMI attribute text by
type; the cells and the readable numbers of tables."""
import math

import numpy as np
import pytest

from gsfmu.formats import exact, fmi_text, formatted, plain, readable


def test_exact_text_reads_back_to_the_same_float():
    rng = np.random.default_rng(0)
    values = np.concatenate([rng.normal(size=200) * 10.0 ** rng.integers(-300, 300, 200),
                             [0.0, -0.0, 5e-324, 1.7976931348623157e308, 0.1, 1 / 3]])
    for v in values:
        assert float(exact(v)) == v and math.copysign(1.0, float(exact(v))) == math.copysign(1.0, v)
    assert exact(np.float32(0.1)) == exact(float(np.float32(0.1)))
    assert exact(3) == "3.0" and exact(float("inf")) == "inf" and math.isnan(float(exact(float("nan"))))


@pytest.mark.parametrize("typ, value, text", [("Real", 0.25, "0.25"), ("Real", 2, "2.0"), ("Integer", 7.0, "7"),
                                              ("Integer", np.int64(-3), "-3"), ("Boolean", True, "true"),
                                              ("Boolean", 0, "false"), ("String", "a,b", "a,b")])
def test_fmi_text_by_type(typ, value, text):
    assert fmi_text(typ, value) == text


def test_plain_cells():
    assert plain(None) == "" and plain(1e-17) == "1e-17" and float(plain(2 / 3)) == 2 / 3
    assert plain(3) == "3" and plain("ok") == "ok" and plain(True) == "True"


def test_readable_numbers():
    assert readable(math.pi) == "3.142" and readable(math.pi, 6) == "3.14159" and readable(12345678.9) == "1.235e+07"
    assert readable(None) == readable(float("nan")) == readable(float("inf")) == "-"
    assert readable(np.bool_(True)) == "yes" and readable(False) == "no" and readable(np.int32(42)) == "42"


def test_formatted_figures():
    assert formatted(math.pi, ".4f") == "3.1416" and formatted(None, ".4f") == "-" and formatted(None, "g", "n/a") == "n/a"
