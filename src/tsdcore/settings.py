"""One parser for settings, wherever they come from.

Every CLI takes ``--set key=value`` items (:func:`parse_assignments`), and every typed settings
dataclass (``TSDConfig``, ``PolicyConfig``, ``BuildParams``, ``ExpansionParams``) is made from a
mapping by :func:`from_mapping`, which converts each value to its field's annotated type with
:func:`coerce`. A value may be typed already (from YAML or JSON) or a string (from a command line,
or nested in ``snakemake --config``, which delivers nested numbers as strings); a string is read
as YAML unless the field wants a string. :func:`parse_value` is that reading, shared with the
workflow's schema-driven coercion (:func:`tsdpipe.workflow.config.coerce_strings`).
:func:`schema_errors` checks values against a JSON schema with one readable line per problem.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import yaml

if TYPE_CHECKING:
    import jsonschema


def parse_value(text: str) -> Any:
    """The value a command-line string stands for: a YAML scalar or flow collection, else the text.

    ``"3"`` -> 3, ``"1.5"`` -> 1.5, ``"null"`` -> None, ``"[32, 64]"`` -> [32, 64],
    ``"a: b: c"`` (not YAML) -> ``"a: b: c"``.
    """
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def parse_assignments(items: Sequence[str], option: str = "--set") -> dict[str, str]:
    """``["lr=3e-4", "seed=1"]`` -> ``{"lr": "3e-4", "seed": "1"}``; a malformed item is named.

    Values stay strings here: :func:`coerce` reads them for the field they are meant for.
    """
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{option} expects key=value, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def _type_name(kind: Any) -> str:
    return getattr(kind, "__name__", None) or str(kind).replace("typing.", "")


def coerce(value: Any, kind: Any) -> Any:
    """``value`` as type ``kind`` (a field annotation); ValueError if it is not one.

    Handles ``bool``, ``int`` (also from an integral float or a string such as ``"1e4"``),
    ``float``, ``str``, ``X | None`` (``None``, ``"null"`` or ``"none"``), and tuples
    ``tuple[X, ...]`` / ``tuple[X, Y]`` (from a list, a YAML flow list or ``"a,b,c"``).
    """
    origin = typing.get_origin(kind)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(kind)
        if type(None) in options and (value is None or (isinstance(value, str) and value.strip().lower() in ("null", "none"))):
            return None
        for option in options:
            if option is type(None):
                continue
            try:
                return coerce(value, option)
            except ValueError:
                pass
        raise ValueError(f"{value!r} is not {_type_name(kind)}")
    if origin is tuple:
        items = value
        if isinstance(value, str):
            parsed = parse_value(value)
            items = parsed if isinstance(parsed, list) else [s.strip() for s in value.split(",") if s.strip()]
        if not isinstance(items, (list, tuple)):
            raise ValueError(f"{value!r} is not a list")
        args = typing.get_args(kind)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(item, args[0]) for item in items)
        if len(items) != len(args):
            raise ValueError(f"{value!r} should have {len(args)} values")
        return tuple(coerce(item, arg) for item, arg in zip(items, args))
    if kind is str:
        if isinstance(value, str):
            return value
        raise ValueError(f"{value!r} is not a string")
    given = value
    if isinstance(value, str) and kind in (bool, int, float):
        text = value.strip()
        parsed = parse_value(text)
        if kind is bool and isinstance(parsed, int) and parsed in (0, 1):
            parsed = bool(parsed)
        if kind in (int, float) and isinstance(parsed, str):
            try:
                parsed = float(text)
            except ValueError:
                pass
        value = parsed
    if kind is bool:
        if isinstance(value, bool):
            return value
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
    elif kind is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    else:
        raise TypeError(f"coerce: unsupported field type {kind!r}")
    raise ValueError(f"{given!r} is not {_type_name(kind)}")


def field_types(cls) -> dict[str, Any]:
    """Field name -> resolved annotation of a dataclass (annotations may be strings)."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls)}


def from_mapping(cls, values: Mapping[str, Any] | None, *, what: str, base: Any = None):
    """An instance of dataclass ``cls``: ``base`` (or the defaults) with ``values`` replacing fields.

    Every value is converted with :func:`coerce`. ValueError naming the key for an unknown field,
    ``"unknown <what> parameter(s) [...]; known: [...]"``, or for a value of the wrong type,
    ``"<what> parameter '<key>': <reason> (expected <type>)"``.
    """
    values = dict(values or {})
    kinds = field_types(cls)
    unknown = sorted(set(values) - set(kinds))
    if unknown:
        raise ValueError(f"unknown {what} parameter(s) {unknown}; known: {sorted(kinds)}")
    converted = {}
    for name, value in values.items():
        try:
            converted[name] = coerce(value, kinds[name])
        except ValueError as err:
            raise ValueError(f"{what} parameter {name!r}: {err} (expected {_type_name(kinds[name])})") from None
    if base is not None:
        return dataclasses.replace(base, **converted)
    return cls(**converted)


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


def schema_errors(values: dict, schema: dict) -> list[str]:
    """One line per violation of the schema, e.g. ``demos: unknown key(s) 'n_demo'; allowed: ...``."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema)
    errors = sorted(validator.iter_errors(values), key=lambda e: list(map(str, e.absolute_path)))
    return [_describe(e) for e in errors]
