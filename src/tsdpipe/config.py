"""Configuration checks with short messages that name the key and what is allowed.

The Snakefile calls :func:`config_errors` before Snakemake's own schema validation (which fills
the defaults) so that a typo stops the run with one readable line instead of a schema dump.
"""

from __future__ import annotations

from pathlib import Path

import jsonschema
import yaml


def load_schema(path: str | Path) -> dict:
    with open(path) as f:
        return yaml.safe_load(f)


def _location(error: jsonschema.ValidationError) -> str:
    return ".".join(str(p) for p in error.absolute_path) or "<top level>"


def _describe(error: jsonschema.ValidationError) -> str:
    where = _location(error)
    schema = error.schema
    if error.validator == "additionalProperties":
        allowed = sorted(schema.get("properties", {}))
        unknown = sorted(set(error.instance) - set(allowed))
        return f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; allowed: {', '.join(allowed)}"
    if error.validator == "enum":
        return f"{where}: {error.instance!r} is not allowed; choose one of {schema['enum']}"
    if error.validator == "type":
        return f"{where}: {error.instance!r} should be of type {schema['type']}"
    if error.validator in ("minimum", "maximum", "exclusiveMinimum", "exclusiveMaximum"):
        return f"{where}: {error.instance!r} violates {error.validator} {error.validator_value}"
    return f"{where}: {error.message}"


def config_errors(config: dict, schema: dict) -> list[str]:
    """One line per violation of the schema, e.g. ``demos: unknown key(s) 'n_demo'; allowed: ...``."""
    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(config), key=lambda e: list(map(str, e.absolute_path)))
    return [_describe(e) for e in errors]
