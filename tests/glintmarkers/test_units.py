import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from glintmarkers.errors import UsageError
from glintmarkers.units import format_length, parse_length, parse_size


@pytest.mark.parametrize(
    ("text", "mm"),
    [
        ("15cm", 150.0),
        ("150mm", 150.0),
        ("0.15m", 150.0),
        ("6in", 152.4),
        ('6"', 152.4),
        ("6 inch", 152.4),
        ("12.5 mm", 12.5),
        (".5cm", 5.0),
        ("1e2mm", 100.0),
        ("250um", 0.25),
        ("15CM", 150.0),
    ],
)
def test_lengths_with_units(text, mm):
    assert parse_length(text) == pytest.approx(mm)


def test_bare_number_rejected_with_hint():
    with pytest.raises(UsageError, match=r"--span: a bare number '15' is ambiguous.*did you mean 15mm or 15cm\?"):
        parse_length("15", what="--span")


@pytest.mark.parametrize("text", ["0cm", "-1mm", "0", "-0.0mm"])
def test_zero_and_negative_rejected(text):
    with pytest.raises(UsageError, match=r"positive|bare number"):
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


def test_zero_only_where_allowed():
    assert parse_length("0mm", allow_zero=True) == 0.0
    assert parse_length("0", allow_zero=True) == 0.0  # zero needs no unit
    with pytest.raises(UsageError, match="zero or positive"):
        parse_length("-1mm", allow_zero=True)
    with pytest.raises(UsageError, match="bare number"):
        parse_length("2", allow_zero=True)


@pytest.mark.parametrize(
    ("text", "bare", "mm"),
    [
        ("300x200mm", None, (300.0, 200.0)),
        ("22cmx20cm", None, (220.0, 200.0)),
        ("30x20cm", None, (300.0, 200.0)),
        ("220x220", "mm", (220.0, 220.0)),
        ("10x2mm", "mm", (10.0, 2.0)),
        ("8 × 2 mm", None, (8.0, 2.0)),
    ],
)
def test_sizes(text, bare, mm):
    assert parse_size(text, bare_unit=bare) == pytest.approx(mm)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("220x220", "bare size '220x220' is ambiguous"),
        ("axb", "cannot read"),
        ("0x5mm", "must be positive"),
        ("10x5furlong", "unknown unit"),
    ],
)
def test_bad_sizes(text, message):
    with pytest.raises(UsageError, match=message):
        parse_size(text, what="--page")
