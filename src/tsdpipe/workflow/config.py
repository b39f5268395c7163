"""What the Snakefile does to a config besides Snakemake's own validation.

Before it: :func:`coerce_strings` gives ``--config`` strings the types the schema asks for, and
:func:`tsdcore.settings.schema_errors` stops a typo with one readable line per problem instead of
a schema dump. After it (defaults filled): :func:`cross_field_errors`, what spans sections.
"""

from __future__ import annotations


def _parse_scalar(text: str, types: list[str]):
    """The value a command-line string stands for, if the schema wants a non-string type."""
    from tsdcore.settings import parse_value

    if "string" in types:
        return text
    value = parse_value(text)
    wanted = {"integer": int, "number": (int, float), "boolean": bool, "null": type(None)}
    ok = any(isinstance(value, wanted[t]) and not (t != "boolean" and isinstance(value, bool))
             for t in types if t in wanted)
    return value if ok else text


def _resolved(schema: dict, root: dict) -> dict:
    """``schema`` with a local ``$ref`` (``#/...``) merged in (its own keywords win)."""
    ref = schema.get("$ref")
    if not isinstance(ref, str) or not ref.startswith("#/"):
        return schema
    target = root
    for part in ref[2:].split("/"):
        target = target[part]
    return {**_resolved(target, root), **{k: v for k, v in schema.items() if k != "$ref"}}


def coerce_strings(config, schema: dict, root: dict | None = None):
    """Turn strings into the numbers/booleans/nulls the schema asks for, in place.

    ``snakemake --config demos='{n_demos: 5}'`` delivers nested values as strings; this makes
    them what a YAML config file would have given. ``root`` (default ``schema``) resolves ``$ref``.
    """
    root = schema if root is None else root
    schema = _resolved(schema, root)
    types = schema.get("type", [])
    types = [types] if isinstance(types, str) else list(types)
    if isinstance(config, dict):
        properties, others = schema.get("properties", {}), schema.get("additionalProperties")
        for key in config:
            sub = properties.get(key, others if isinstance(others, dict) else None)
            if sub is not None:
                config[key] = coerce_strings(config[key], sub, root)
        return config
    if isinstance(config, list) and "items" in schema:
        return [coerce_strings(item, schema["items"], root) for item in config]
    if isinstance(config, str):
        return _parse_scalar(config, types)
    return config


def task_build_settings(config: dict, task: str | None = None) -> dict:
    """The build settings of a task's datasets: the ``datasets`` section's, with the task's own
    (``datasets.tasks.<task>``) over them; the section's alone for ``task`` None (recordings).

    Values are as the config holds them (an override from ``--config`` may still be a string,
    which the build CLI converts like any ``--set`` value).
    """
    import dataclasses

    from tsdpipe.datasets.registry import BuildParams

    section = config["datasets"]
    settings = {f.name: section[f.name] for f in dataclasses.fields(BuildParams)}
    if task is not None:
        settings.update(section.get("tasks", {}).get(task, {}))
    return settings


def cross_field_errors(config: dict) -> list[str]:
    """Problems between sections that a schema cannot express (config with defaults filled)."""
    import dataclasses

    from tsdpipe.datasets.registry import DATASETS, BuildParams, settings_from_mapping

    build = BuildParams(**task_build_settings(config))
    problems = [f"datasets: {problem}" for problem in build.conflicts()]
    known = [f.name for f in dataclasses.fields(BuildParams)]
    for task, overrides in config["datasets"].get("tasks", {}).items():
        where = f"datasets.tasks.{task}"
        unknown = sorted(set(overrides) - set(known))
        if unknown:
            problems.append(f"{where}: unknown setting(s) {unknown}; known: {known}")
            continue
        try:
            settings_from_mapping(BuildParams, task_build_settings(config, task), what=where)
        except ValueError as err:
            problems.append(str(err))
    expansion = [n for n in config["datasets"]["names"] if DATASETS[n].kind == "expansion"]
    if expansion and config["demos"]["source"] != "scripted":
        problems.append(f"datasets.names: {', '.join(expansion)} re-record demos with the scripted expert, which "
                        f"needs demos.source scripted (not {config['demos']['source']!r}); remove them from "
                        "datasets.names")
    return problems
