"""Dataset names from the config schema, and the build settings' dataclasses checked against it
(tsdpipe/datasets/registry.py)."""

from __future__ import annotations

import dataclasses
import typing

import pytest

from tsdpipe.datasets import registry


JSON_TYPES = {int: "integer", float: "number", str: "string", bool: "boolean", type(None): "null"}


def _json_types(annotation) -> set[str]:
    members = typing.get_args(annotation) or (annotation,)
    return {JSON_TYPES[member] for member in members}


@pytest.mark.parametrize("cls, section", [
    (registry.BuildParams, lambda s: {k: v for k, v in s.items() if k not in ("names", "expansion", "tasks")}),
    (registry.ExpansionParams, lambda s: s["expansion"]["properties"]),
])
def test_the_schema_documents_exactly_the_settings_fields(cls, section):
    props = section(registry.datasets_schema()["properties"])
    hints = typing.get_type_hints(cls)
    fields = dataclasses.fields(cls)
    assert [f.name for f in fields] == list(props)
    assert {f.name: f.default for f in fields} == {name: prop["default"] for name, prop in props.items()}
    schema_types = {name: {prop["type"]} if isinstance(prop["type"], str) else set(prop["type"])
                    for name, prop in props.items()}
    assert {f.name: _json_types(hints[f.name]) for f in fields} == schema_types
    for f in fields:
        assert f"{f.name} :" in cls.__doc__  # every field is documented


def test_dataset_names_and_rules_are_the_schema_s():
    section = registry.datasets_schema()["properties"]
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
