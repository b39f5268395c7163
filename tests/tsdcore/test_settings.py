"""One parser for every setting: ``--set`` items and typed fields (tsdcore/settings.py)."""

from __future__ import annotations

import dataclasses

import pytest

from tsdcore.settings import coerce, from_mapping, parse_assignments, parse_value


@pytest.mark.parametrize("value, kind, expected", [
    ("3", int, 3), ("1e4", int, 10000), (4.0, int, 4), ("0.25", float, 0.25), (2, float, 2.0),
    ("true", bool, True), ("0", bool, False), ("null", float | None, None), (None, int | None, None),
    ("7", int | None, 7), ("32,64,128", tuple[int, ...], (32, 64, 128)), ("[32, 64]", tuple[int, ...], (32, 64)),
    ([0.9, 0.95], tuple[float, float], (0.9, 0.95)), ("on", str, "on"), ("a,b", tuple[str, ...], ("a", "b")),
])
def test_values_become_the_field_type(value, kind, expected):
    got = coerce(value, kind)
    assert got == expected and type(got) is type(expected)


@pytest.mark.parametrize("value, kind", [
    ("1.5", int), (True, int), ("abc", float), ("maybe", bool), (3, str), ("1,2,3", tuple[float, float]),
    ("x", int | None),
])
def test_a_value_of_the_wrong_type_is_refused(value, kind):
    with pytest.raises(ValueError):
        coerce(value, kind)


def test_parse_value_reads_yaml_and_keeps_other_text():
    assert parse_value("[1, 2]") == [1, 2] and parse_value("null") is None and parse_value("a: b: c") == "a: b: c"


def test_assignments_name_a_malformed_item():
    assert parse_assignments(["lr=3e-4", " seed = 1 "]) == {"lr": "3e-4", "seed": "1"}
    with pytest.raises(ValueError, match="--tag expects key=value, got 'oops'"):
        parse_assignments(["oops"], "--tag")


@dataclasses.dataclass(frozen=True)
class Probe:
    steps: int = 1
    cap: float | None = None


def test_from_mapping_names_an_unknown_key_and_a_bad_value():
    assert from_mapping(Probe, {"steps": "5", "cap": "0.5"}, what="probe") == Probe(5, 0.5)
    assert from_mapping(Probe, {"cap": "null"}, what="probe", base=Probe(steps=9)) == Probe(9, None)
    with pytest.raises(ValueError, match=r"unknown probe parameter\(s\) \['stpes'\]; known: \['cap', 'steps'\]"):
        from_mapping(Probe, {"stpes": 2}, what="probe")
    with pytest.raises(ValueError, match=r"probe parameter 'steps': '2.5' is not int \(expected int\)"):
        from_mapping(Probe, {"steps": "2.5"}, what="probe")
