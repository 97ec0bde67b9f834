import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from glintmarkers.errors import UsageError
from glintmarkers.units import format_length, parse_length


@pytest.mark.parametrize(
    ("text", "mm"),
    [("15cm", 150.0), ("150mm", 150.0), ("0.15m", 150.0), ("6in", 152.4), ('6"', 152.4), ("6 inch", 152.4),
     ("12.5 mm", 12.5), (".5cm", 5.0), ("1e2mm", 100.0), ("250um", 0.25), ("15CM", 150.0)],
)
def test_lengths_with_units(text, mm):
    assert parse_length(text) == pytest.approx(mm)


def test_bare_number_rejected_with_hint():
    with pytest.raises(UsageError, match=r"--span: a bare number '15' is ambiguous.*did you mean 15mm or 15cm\?"):
        parse_length("15", what="--span")


@pytest.mark.parametrize("text", ["0cm", "-1mm", "0", "-0.0mm"])
def test_zero_and_negative_rejected(text):
    with pytest.raises(UsageError, match="positive|bare number"):
        parse_length(text)


@pytest.mark.parametrize("text", ["15furlong", "cm", "", "abc", "15 c m", "1.2.3mm"])
def test_unreadable_or_unknown_unit(text):
    with pytest.raises(UsageError):
        parse_length(text)


@given(st.floats(min_value=1e-3, max_value=1e6, allow_nan=False), st.sampled_from(["mm", "cm", "m", "in"]))
def test_round_trip_through_text(value, unit):
    factor = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}[unit]
    assert math.isclose(parse_length(f"{value!r}{unit}"), value * factor, rel_tol=1e-12)


def test_format_length():
    assert format_length(150.0) == "150 mm"
