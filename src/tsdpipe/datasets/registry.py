"""The paper's datasets and the settings that build them.

Dataset names come from the config schema (``tsdpipe/config.schema.yaml``, the names it allows).
The build settings are dataclasses, like every settings class of the project (``TSDConfig``,
``PolicyConfig``): :class:`BuildParams` and :class:`ExpansionParams` hold their names, types and
defaults; the schema documents them and holds their bounds, and ``tests/tsdpipe/test_registry.py``
checks that the two agree. This module imports only the standard library and ``yaml``: the
workflow imports it on every ``snakemake`` call.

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
# Built from the demos and their TSD masks (condensed, random and ablation sets).
MASKED_DATASETS = tuple(name for name in SLICED_DATASETS if name not in FULL_DATASETS)


def dataset_spec(name: str) -> DatasetSpec:
    try:
        return DATASETS[name]
    except KeyError:
        raise ValueError(f"unknown dataset {name!r}; known: {sorted(DATASETS)}") from None


def sort_by_dataset(table, columns: list[str]):
    """Sort a DataFrame by ``columns``; the ``dataset`` column in the paper's order (A1 ... ablations)."""
    order = {name: i for i, name in enumerate(DATASETS)}
    return table.sort_values(columns, key=lambda c: c.map(order) if c.name == "dataset" else c)


@dataclass(frozen=True)
class BuildParams:
    """What every dataset of a task is built with: the ``datasets`` section of the config, less
    its dataset list and expansion block.

    These fields are the settings' names, types and defaults; the schema's ``datasets`` section
    documents them with the same names and defaults (a test keeps the two equal) and holds their
    bounds and choices, which :func:`settings_from_mapping` checks.

    Attributes
    ----------
    a_fraction : float
        Share of the demos in the base subset A, in (0, 1].
    budget_fraction : float or None
        Frame budget of TSD-condensed datasets as a share of the full frame count; None keeps the
        salient frames only.
    margin : int
        Frames added on each side of every salient interval.
    chunk_frames : int
        Length of the random baseline's contiguous chunks (frames).
    min_segment_frames : int
        Kept segments shorter than this are dropped and counted (frames).
    valid_fraction : float
        Share of source demos whose segments form ``mask/valid``.
    seed : int
        Seed of the subset draw, tie-breaking and random chunks (and of the expansion's held-out
        order and re-recording noise).
    transitional : str
        How a condensed dataset's transitional frames are chosen, one of
        :data:`TRANSITIONAL_RULES` (:func:`tsdpipe.datasets.selection.condense`).
    layout : str
        How a condensed or random dataset stores its kept frames, one of :data:`LAYOUTS`:
        ``segments`` (every kept run its own demo), ``whole_demos`` (every source demo with a
        kept frame whole, its kept frames marked as the only training-window anchors) or
        ``joined`` (every source demo's kept frames joined into one shorter demo).
    """

    a_fraction: float = 0.5
    budget_fraction: float | None = 0.75
    margin: int = 2
    chunk_frames: int = 16
    min_segment_frames: int = 4
    valid_fraction: float = 0.1
    seed: int = 0
    transitional: str = "random_chunks"
    layout: str = "segments"

    def conflicts(self) -> list[str]:
        """Settings that are valid alone and not together, in words (empty: none)."""
        if self.transitional == "decimated" and self.layout == "segments":
            return ["transitional 'decimated' keeps single frames of every transit, which layout 'segments' "
                    f"would drop as runs shorter than min_segment_frames={self.min_segment_frames}; use layout "
                    "'whole_demos' or 'joined'"]
        return []


@dataclass(frozen=True)
class ExpansionParams:
    """The budget of the expansion datasets (the config's ``datasets.expansion`` block).

    Attributes
    ----------
    held_out_share : float
        Share of the held-out demos (those not in A, in a seeded order) whose salient intervals
        are re-recorded, in (0, 1].
    max_new_frames : int or None
        Cap on the frames added to A3 (intervals that would exceed it are skipped); None: no cap.
    """

    held_out_share: float = 1.0
    max_new_frames: int | None = None


def settings_schema(cls: type) -> dict:
    """The schema section that checks a settings class's values: its fields' properties only."""
    section = datasets_schema() if cls is BuildParams else datasets_schema()["properties"]["expansion"]
    names = [f.name for f in dataclasses.fields(cls)]
    return {**section, "properties": {name: section["properties"][name] for name in names},
            "additionalProperties": False}


# How the transitional frames of condensed datasets are chosen (``tsdpipe.datasets.selection.condense``).
TRANSITIONAL_RULES = tuple(datasets_schema()["properties"]["transitional"]["enum"])
# How condensed and random datasets store their kept frames (``tsdpipe.datasets.build``).
LAYOUTS = tuple(datasets_schema()["properties"]["layout"]["enum"])


def settings_from_mapping(cls: type, values: Mapping[str, Any] | None, *, what: str):
    """An instance of :class:`BuildParams` or :class:`ExpansionParams` from ``values`` (strings or typed).

    Values are converted to the field types (:func:`tsdcore.settings.from_mapping`), then checked
    against the schema's bounds and choices; ValueError naming the key otherwise.
    """
    from tsdcore.settings import from_mapping
    from tsdcore.settings import schema_errors

    params = from_mapping(cls, values, what=what)
    problems = schema_errors(dataclasses.asdict(params), settings_schema(cls))
    problems += [] if problems or cls is not BuildParams else params.conflicts()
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
