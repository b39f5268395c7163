"""The paper's datasets and the settings that build them, derived from the config schema.

``tsdpipe/config.schema.yaml`` is the one place where dataset names and the ``datasets`` settings
(names, defaults, types, bounds, descriptions) are written; this module reads it, so the workflow,
the CLIs and the code agree by construction. It imports only the standard library and ``yaml``:
the workflow imports it on every ``snakemake`` call.

Dataset names follow one grammar: a subset letter, a kind digit and an optional variant.

``A`` / ``B``
    the base subset (``a_fraction`` of the demos, drawn from a seed) / the full set.
``3`` (full)
    whole trajectories.
``2`` (TSD-condensed)
    every precise and agile frame (each salient interval widened by ``margin`` frames), plus
    transitional frames up to the frame budget.
``1`` (random)
    the same trajectories and exactly as many frames as ``2``, in random contiguous chunks.
``_no_agile`` / ``_no_precise`` (on ``B2``)
    ablations: built from the precise (agile) mask alone, same budget.
``_expand_salient`` / ``_expand_full`` (on ``A3``)
    dataset expansion: ``A3`` plus new recordings of salient intervals of the held-out demos
    (B minus A) / plus as many frames of whole held-out demos. Built together by
    :mod:`tsdpipe.datasets.expansion` (they need the simulator).
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import yaml

# Shipped inside the package (package data), so an installed tsdpipe finds it wherever it lives.
SCHEMA_PATH = Path(__file__).resolve().parents[1] / "config.schema.yaml"


@lru_cache(maxsize=None)
def config_schema() -> dict:
    """The workflow's config schema (:data:`SCHEMA_PATH`)."""
    with open(SCHEMA_PATH) as handle:
        return yaml.safe_load(handle)


def datasets_schema() -> dict:
    """The schema of the config's ``datasets`` section."""
    return config_schema()["properties"]["datasets"]


@dataclass(frozen=True)
class DatasetSpec:
    """What one dataset keeps.

    Attributes
    ----------
    name : dataset name in tables (``A1`` ... ``B3``, ablations).
    subset : ``"A"`` (base subset) or ``"B"`` (all demos).
    kind : ``"full"``, ``"tsd"`` (condensed), ``"random"`` (matched to the ``tsd`` dataset
        of the same subset and saliency classes) or ``"expansion"`` (built by
        :mod:`tsdpipe.datasets.expansion`).
    use_precise, use_agile : which saliency classes count as salient.
    """

    name: str
    subset: str
    kind: str
    use_precise: bool = True
    use_agile: bool = True

    @property
    def matched_tsd(self) -> str:
        """Name of the condensed dataset whose frame count a random baseline matches."""
        return f"{self.subset}2"


KINDS = {"1": "random", "2": "tsd", "3": "full"}
NAME_PATTERN = re.compile(r"(?P<subset>[AB])(?P<kind>[123])(?:_(?P<variant>no_agile|no_precise|expand_salient|expand_full))?")


def spec_from_name(name: str) -> DatasetSpec:
    """The :class:`DatasetSpec` a dataset name stands for; ValueError naming a name outside the grammar."""
    match = NAME_PATTERN.fullmatch(name)
    variant = match and match["variant"]
    if not match or (variant and variant.startswith("no_") and match[0][:2] != "B2") or (
            variant and variant.startswith("expand_") and match[0][:2] != "A3"):
        raise ValueError(f"dataset name {name!r} is not one of: A1-A3, B1-B3, B2_no_agile, B2_no_precise, "
                         "A3_expand_salient, A3_expand_full")
    kind = "expansion" if variant and variant.startswith("expand_") else KINDS[match["kind"]]
    return DatasetSpec(name, match["subset"], kind, use_precise=variant != "no_precise",
                       use_agile=variant != "no_agile")


# Every dataset the schema allows, in the schema's (the paper's) order.
DATASETS: dict[str, DatasetSpec] = {
    name: spec_from_name(name) for name in datasets_schema()["properties"]["names"]["items"]["enum"]
}
# Datasets ``tsdpipe.datasets build`` makes from demos and masks alone (expansion needs the simulator).
SLICED_DATASETS = tuple(name for name, spec in DATASETS.items() if spec.kind != "expansion")
EXPANSION_DATASETS = tuple(name for name, spec in DATASETS.items() if spec.kind == "expansion")
# Whole trajectories: built without TSD masks.
FULL_DATASETS = tuple(name for name, spec in DATASETS.items() if spec.kind == "full")


def dataset_spec(name: str) -> DatasetSpec:
    try:
        return DATASETS[name]
    except KeyError:
        raise ValueError(f"unknown dataset {name!r}; known: {sorted(DATASETS)}") from None


def sort_by_dataset(table, columns: list[str]):
    """Sort a DataFrame by ``columns``; the ``dataset`` column in the paper's order (A1 ... ablations)."""
    order = {name: i for i, name in enumerate(DATASETS)}
    return table.sort_values(columns, key=lambda c: c.map(order) if c.name == "dataset" else c)


_JSON_TYPES = {"integer": int, "number": float, "string": str, "boolean": bool}


def _annotation(prop: dict) -> Any:
    kinds = prop["type"] if isinstance(prop["type"], list) else [prop["type"]]
    scalar = [_JSON_TYPES[k] for k in kinds if k != "null"]
    if len(scalar) != 1:
        raise TypeError(f"settings_class: unsupported schema type {prop['type']!r}")
    return scalar[0] | None if "null" in kinds else scalar[0]


def settings_class(class_name: str, section: dict, exclude: tuple[str, ...] = ()) -> type:
    """A frozen dataclass with one field per scalar property of a schema section.

    Field names, types and defaults are the schema's; the docstring lists its descriptions.
    """
    props = {key: prop for key, prop in section["properties"].items() if key not in exclude}
    cls = dataclasses.make_dataclass(
        class_name,
        [(key, _annotation(prop), dataclasses.field(default=prop["default"])) for key, prop in props.items()],
        frozen=True,
    )
    cls.__module__ = __name__
    cls.__doc__ = (f"Settings from the config schema ({SCHEMA_PATH.name}), one field per key.\n\n"
                   "Attributes\n----------\n"
                   + "".join(f"{key} : {' '.join(prop['description'].split())}\n" for key, prop in props.items()))
    cls.schema = {**section, "properties": props, "additionalProperties": False}
    return cls


# The ``datasets`` section without its dataset list and expansion block: what every dataset of a
# task is built with.
BuildParams = settings_class("BuildParams", datasets_schema(), exclude=("names", "expansion"))
# The ``datasets.expansion`` block: the budget of the expansion datasets.
ExpansionParams = settings_class("ExpansionParams", datasets_schema()["properties"]["expansion"])
# How the transitional frames of condensed datasets are chosen (``tsdpipe.datasets.selection.condense``).
TRANSITIONAL_RULES = tuple(BuildParams.schema["properties"]["transitional"]["enum"])


def settings_from_mapping(cls: type, values: Mapping[str, Any] | None, *, what: str):
    """An instance of a :func:`settings_class` class from ``values`` (strings or typed).

    Values are converted to the field types (:func:`tsdcore.settings.from_mapping`), then checked
    against the schema's bounds and choices; ValueError naming the key otherwise.
    """
    from tsdcore.settings import from_mapping
    from tsdcore.settings import schema_errors

    params = from_mapping(cls, values, what=what)
    problems = schema_errors(dataclasses.asdict(params), cls.schema)
    if problems:
        raise ValueError(f"{what}: " + "; ".join(problems))
    return params


def settings_from_args(items, *classes: type) -> tuple:
    """One instance per class from ``--set key=value`` items, each key going to the class that has it.

    ValueError for a key no class has (naming it and the known keys) or a bad value.
    """
    from tsdcore.settings import parse_assignments

    values = parse_assignments(items)
    owned = {f.name: cls for cls in classes for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(owned))
    if unknown:
        raise ValueError(f"--set: unknown setting(s) {unknown}; known: {sorted(owned)}")
    return tuple(settings_from_mapping(cls, {k: v for k, v in values.items() if owned[k] is cls},
                                       what=f"datasets{'.expansion' if cls is ExpansionParams else ''}")
                 for cls in classes)
