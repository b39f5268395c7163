"""Dataset names and settings derived from the config schema (tsdpipe/datasets/registry.py)."""

from __future__ import annotations

import dataclasses

import pytest

from tsdpipe.datasets import registry


def test_dataset_settings_are_the_schema_section():
    section = registry.datasets_schema()["properties"]
    fields = {f.name: f for f in dataclasses.fields(registry.BuildParams)}
    assert set(fields) == set(section) - {"names", "expansion"}
    assert {name: f.default for name, f in fields.items()} == {name: section[name]["default"] for name in fields}
    assert registry.TRANSITIONAL_RULES == tuple(section["transitional"]["enum"])
    assert list(registry.DATASETS) == section["names"]["items"]["enum"]


def test_dataset_settings_are_checked_against_the_schema_bounds():
    (params,) = registry.settings_from_args(["margin=3", "budget_fraction=null"], registry.BuildParams)
    assert params.margin == 3 and params.budget_fraction is None
    with pytest.raises(ValueError, match="margin"):
        registry.settings_from_args(["margin=-1"], registry.BuildParams)
    with pytest.raises(ValueError, match="transitional"):
        registry.settings_from_args(["transitional=everything"], registry.BuildParams)
    with pytest.raises(ValueError, match=r"unknown setting\(s\) \['held_out_share'\]"):
        registry.settings_from_args(["held_out_share=0.5"], registry.BuildParams)
    build, expansion = registry.settings_from_args(["held_out_share=0.5", "seed=2"], registry.BuildParams,
                                                    registry.ExpansionParams)
    assert (build.seed, expansion.held_out_share, expansion.max_new_frames) == (2, 0.5, None)


@pytest.mark.parametrize("name, subset, kind, precise, agile", [
    ("A1", "A", "random", True, True), ("B3", "B", "full", True, True), ("B2_no_agile", "B", "tsd", True, False),
    ("B2_no_precise", "B", "tsd", False, True), ("A3_expand_full", "A", "expansion", True, True),
])
def test_dataset_names_follow_one_grammar(name, subset, kind, precise, agile):
    assert registry.spec_from_name(name) == registry.DatasetSpec(name, subset, kind, precise, agile)


@pytest.mark.parametrize("name", ["C2", "A2_no_agile", "B3_expand_full", "B2_no_both", "b2"])
def test_a_name_outside_the_grammar_is_refused(name):
    with pytest.raises(ValueError, match=repr(name)):
        registry.spec_from_name(name)
