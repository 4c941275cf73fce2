"""Load, override and validate model configurations.

``load_config(path, overrides)`` reads YAML, applies ``--set dotted.path=VALUE`` overrides,
converts the raw mapping into the typed dataclasses of :mod:`vfapipe.config.schema`
(:func:`from_dict`, driven by the type hints and the ``option`` metadata: unit, bounds,
length) and runs the cross-field checks of :func:`validate_model`.  Every problem raises a
:class:`~vfapipe.config.errors.ConfigError` naming the YAML path of the bad value.

YAML is read with a strict SafeLoader variant: only ``true``/``false`` are booleans (``yes``,
``on`` stay strings), ``1e9`` is a float (PyYAML's YAML 1.1 rules would make it a string)
and duplicate keys are errors.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
import re
import types
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

import numpy as np
import yaml

from vfapipe.config.errors import ConfigError
from vfapipe.config.schema import ModelConfig, SectionConfig, SegmentConfig

__all__ = [
    "ConfigError",
    "config_from_raw",
    "config_section_dict",
    "describe_bounds",
    "from_dict",
    "load_config",
    "load_raw",
    "node_names_of",
    "parse_yaml",
    "apply_overrides",
    "segment_end_name",
    "validate_model",
]

SECTION_CONSTANTS = ("EA", "GA2", "GA3", "GJ", "EI2", "EI3")
SECTION_MATRICES = ("stiffness_matrix", "compliance_matrix")
SYMMETRY_RTOL = 1e-9

# --------------------------------------------------------------------------------------
# YAML reading
# --------------------------------------------------------------------------------------

_BOOL_TAG = "tag:yaml.org,2002:bool"
_FLOAT_TAG = "tag:yaml.org,2002:float"


class _StrictYamlLoader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2 booleans, exponent floats without a dot and no duplicate keys."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:  # unhashable key: let the base class report it
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"found duplicate key {key!r}",
                    key_node.start_mark,
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_StrictYamlLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag != _BOOL_TAG]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_StrictYamlLoader.add_implicit_resolver(
    _BOOL_TAG, re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)
_StrictYamlLoader.add_implicit_resolver(
    _FLOAT_TAG,
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$|^[-+]?\.[0-9_]+[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def parse_yaml(text: str) -> Any:
    """Parse YAML text with the strict loader (true/false only as booleans, ``1e9`` as float).

    The same text is parsed once per process (a `vfa paper` run loads its config once per step and sweep point);
    every call gets its own copy."""
    return copy.deepcopy(_parse_yaml_once(text))


@functools.lru_cache(maxsize=64)
def _parse_yaml_once(text: str) -> Any:
    return yaml.load(text, Loader=_StrictYamlLoader)  # noqa: S506 -- a SafeLoader subclass


def load_raw(path: str | Path) -> dict[str, Any]:
    """Read a config file into a raw mapping; file/YAML problems raise ConfigError naming the file."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(
            str(file), "config file not found", "check the path (e.g. configs/cantilever.yaml)"
        ) from None
    except IsADirectoryError:
        raise ConfigError(str(file), "is a directory, not a config file", "pass a .yaml file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(
            str(file), f"cannot read the config file ({exc})", "check file permissions/encoding"
        ) from None
    try:
        raw = parse_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(
            str(file), f"invalid YAML{where}: {problem}", "check indentation, colons and quoting"
        ) from None
    if not isinstance(raw, dict):
        raise ConfigError(
            str(file),
            f"the file must hold a YAML mapping of options, got {_describe_value(raw)}",
            "start the file with top-level keys such as `name:` and `structure:`",
        )
    return raw


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> ModelConfig:
    """Read, override (``--set dotted.path=VALUE``) and validate a model configuration."""
    return config_from_raw(load_raw(path), overrides)


def config_from_raw(raw: Mapping[str, Any], overrides: Sequence[str] = ()) -> ModelConfig:
    """Apply overrides to a raw mapping, convert it to a ModelConfig and run validate_model."""
    cfg = from_dict(ModelConfig, apply_overrides(dict(raw), overrides))
    validate_model(cfg)
    return cfg


# --------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------


def _join_key(path: str, key: object) -> str:
    return f"{path}.{key}" if path else str(key)


def _join_index(path: str, index: int) -> str:
    return f"{path}[{index}]"


def apply_overrides(raw: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Return a deep copy of ``raw`` with each ``dotted.path=VALUE`` override applied in order.

    VALUE is parsed as YAML (``[0,0,-1000]``, ``1e4``, ``follower``); path parts are mapping keys
    or integer list indices (``loads.0.force_N``); missing intermediate mappings are created.
    """
    result = copy.deepcopy(raw)
    for override in overrides:
        parts, value = _parse_override(override)
        node: Any = result
        path = ""
        for depth, part in enumerate(parts):
            is_last = depth == len(parts) - 1
            if isinstance(node, list):
                if not re.fullmatch(r"[0-9]+", part):
                    raise ConfigError(
                        override,
                        f"'{part}' is not a list index ({path or 'the value'} is a list)",
                        "use 0, 1, ...",
                    )
                key: Any = int(part)
                if key >= len(node):
                    raise ConfigError(
                        _join_index(path, key),
                        f"override '{override}': index {key} is past the end of {path} ({len(node)} entries)",
                        "indices start at 0; to add entries set the whole list, e.g. --set 'loads=[...]'",
                    )
                path = _join_index(path, key)
            elif isinstance(node, dict):
                key = part
                if part not in node and re.fullmatch(r"-?[0-9]+", part) and int(part) in node:
                    key = int(part)
                path = _join_key(path, key)
            else:
                raise ConfigError(
                    override,
                    f"cannot descend into {path}: it holds {_describe_value(node)}, not a mapping or list",
                    "check the dotted path",
                )
            if is_last:
                node[key] = value
            else:
                child = node[key] if isinstance(node, list) else node.get(key)
                if child is None:
                    child = {}
                    node[key] = child
                node = child
    return result


def _parse_override(override: str) -> tuple[list[str], Any]:
    """Split ``dotted.path=VALUE`` into path parts and the YAML-parsed value."""
    key_text, sep, value_text = override.partition("=")
    parts = [part.strip() for part in key_text.split(".")]
    if not sep or not key_text.strip() or any(not part for part in parts):
        raise ConfigError(
            override, "malformed override, expected dotted.path=VALUE", "e.g. --set modes.n_modes=30"
        )
    try:
        value = parse_yaml(value_text)
    except yaml.YAMLError:
        raise ConfigError(
            override,
            "the value is not valid YAML",
            "quote the whole override, e.g. --set 'loads.0.force_N=[0,0,-1000]'",
        ) from None
    return parts, value


# --------------------------------------------------------------------------------------
# Typed conversion
# --------------------------------------------------------------------------------------


def describe_bounds(meta: Mapping[str, Any]) -> str:
    """Bounds of an option as text: '> 0', '>= 0', 'in [0, 1]', 'in (0, 360]', or ''."""
    low, high = meta.get("min"), meta.get("max")
    exclusive = bool(meta.get("exclusive_min"))
    if low is not None and high is not None:
        return f"in {'(' if exclusive else '['}{low:g}, {high:g}]"
    if low is not None:
        return f"{'>' if exclusive else '>='} {low:g}"
    if high is not None:
        return f"<= {high:g}"
    return ""


def _describe_value(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _is_union(tp: Any) -> bool:
    return get_origin(tp) in (Union, types.UnionType)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)


def from_dict(cls: type, raw: Any, path: str = "") -> Any:
    """Validate a raw mapping into dataclass ``cls`` (recursively), naming the YAML path of any error.

    Unknown keys get a did-you-mean suggestion; missing required options are reported; values are
    checked against the field type hints and the ``option`` metadata (unit, min/max, length).
    """
    if raw is None:
        raw = {}
    if not isinstance(raw, Mapping):
        raise ConfigError(
            path or "(top level)",
            f"expected a mapping of {cls.__name__} options, got {_describe_value(raw)}",
            "write `key: value` entries",
        )
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in raw:
        if not isinstance(key, str) or key not in fields:
            close = difflib.get_close_matches(str(key), list(fields), n=1, cutoff=0.6)
            hint = f"did you mean '{close[0]}'?" if close else f"valid options: {', '.join(fields)}"
            raise ConfigError(_join_key(path, key), f"unknown option '{key}' for {cls.__name__}", hint)
    hints = _hints(cls)
    values: dict[str, Any] = {}
    for name, fld in fields.items():
        field_path = _join_key(path, name)
        if name in raw:
            values[name] = _convert(hints[name], raw[name], field_path, fld.metadata)
        elif fld.default is dataclasses.MISSING and fld.default_factory is dataclasses.MISSING:
            doc = fld.metadata.get("doc", "")
            raise ConfigError(field_path, f"missing required option '{name}'", f"add `{name}:` ({doc})")
    return cls(**values)


def _convert(tp: Any, value: Any, path: str, meta: Mapping[str, Any]) -> Any:
    """Convert one raw value to type ``tp`` (dispatch on the type hint)."""
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, path)
    origin = get_origin(tp)
    if origin is Literal:
        return _to_literal(get_args(tp), value, path)
    if _is_union(tp):
        return _to_union(get_args(tp), value, path, meta)
    if tp is bool:
        return _to_bool(value, path)
    if tp is int:
        return _to_int(value, path, meta)
    if tp is float:
        return _to_float(value, path, meta)
    if tp is str:
        return _to_str(value, path)
    if origin is list:
        return _to_list(get_args(tp)[0], value, path, meta)
    if origin is dict:
        key_type, value_type = get_args(tp)
        return _to_dict(key_type, value_type, value, path, meta)
    raise TypeError(f"unsupported schema type {tp!r} at {path}")


def _kind_matches(tp: Any, value: Any) -> bool:
    """Whether a raw value has the shape of type ``tp`` (used to pick a union alternative)."""
    origin = get_origin(tp)
    if tp is type(None):
        return value is None
    if dataclasses.is_dataclass(tp) or origin is dict:
        return isinstance(value, dict)
    if origin is list:
        if not isinstance(value, list):
            return False
        wants_rows = get_origin(get_args(tp)[0]) is list
        return wants_rows == (len(value) > 0 and isinstance(value[0], list))
    if origin is Literal:
        return isinstance(value, str)
    if tp is bool:
        return isinstance(value, bool)
    if tp in (int, float):
        return not isinstance(value, bool | list | dict) and value is not None
    if tp is str:
        return isinstance(value, str)
    return False


def _type_phrase(tp: Any, meta: Mapping[str, Any]) -> str:
    """Short human description of a type ('a number (m)', 'a list of 3 numbers', 'a SectionConfig mapping')."""
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return f"a {tp.__name__} mapping"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin is list:
        length = meta.get("length")
        if get_origin(get_args(tp)[0]) is list:
            return f"a {length}x{length} matrix" if length else "a list of lists (matrix)"
        return f"a list of {length} numbers" if length else "a list"
    if origin is dict:
        return "a mapping"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(tp, str(tp))


def _to_union(alternatives: tuple[Any, ...], value: Any, path: str, meta: Mapping[str, Any]) -> Any:
    if value is None and type(None) in alternatives:
        return None
    candidates = [alt for alt in alternatives if alt is not type(None)]
    if len(candidates) == 1:
        return _convert(candidates[0], value, path, meta)
    for alt in candidates:
        if _kind_matches(alt, value):
            return _convert(alt, value, path, meta)
    expected = " or ".join(_type_phrase(alt, meta) for alt in candidates)
    raise ConfigError(path, f"expected {expected}, got {_describe_value(value)}")


def _to_literal(allowed: tuple[Any, ...], value: Any, path: str) -> Any:
    for option_value in allowed:
        if type(value) is type(option_value) and value == option_value:
            return value
    shown = ", ".join(repr(a) for a in allowed)
    close = (
        difflib.get_close_matches(str(value), [str(a) for a in allowed], n=1)
        if isinstance(value, str)
        else []
    )
    hint = f"did you mean {close[0]!r}?" if close else f"use one of {shown}"
    raise ConfigError(path, f"expected one of {shown}, got {_describe_value(value)}", hint)


def _to_bool(value: Any, path: str) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str):
        raise ConfigError(
            path,
            f"expected true or false, got {_describe_value(value)}",
            "write true or false without quotes",
        )
    raise ConfigError(path, f"expected true or false, got {_describe_value(value)}")


def _parse_number_string(text: str) -> float | None:
    try:
        return float(text.strip())
    except ValueError:
        return None


_NUMBER_WITH_SUFFIX = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\s\d].*?)\s*$")


def _numeric(value: Any, path: str, meta: Mapping[str, Any], expected: str) -> float:
    """A finite float from an int/float or a numeric string; rejects bools, units and NaN/inf."""
    unit = meta.get("unit", "")
    if isinstance(value, str):
        number = _parse_number_string(value)
        if number is None:
            with_suffix = _NUMBER_WITH_SUFFIX.match(value)
            if with_suffix:
                plain = with_suffix.group(1)
                if unit:
                    raise ConfigError(
                        path,
                        f"give a plain number in {unit}, units are fixed by the schema (got {value!r})",
                        f"write {plain}",
                    )
                raise ConfigError(
                    path, f"give a plain number, this option has no unit (got {value!r})", f"write {plain}"
                )
            raise ConfigError(path, f"expected {expected}, got {_describe_value(value)}")
        value = number
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(path, f"expected {expected}, got {_describe_value(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise ConfigError(path, f"expected a finite number, got {value}", "NaN and infinity are not allowed")
    return number


def _check_bounds(number: float, original: Any, path: str, meta: Mapping[str, Any], expected: str) -> None:
    low, high = meta.get("min"), meta.get("max")
    too_low = low is not None and (number <= low if meta.get("exclusive_min") else number < low)
    too_high = high is not None and number > high
    if too_low or too_high:
        raise ConfigError(
            path, f"expected {expected}, got {original!r}", f"use a value {describe_bounds(meta)}"
        )


def _expected_phrase(kind: str, meta: Mapping[str, Any]) -> str:
    bounds = describe_bounds(meta)
    unit = meta.get("unit", "")
    return kind + (f" {bounds}" if bounds else "") + (f" ({unit})" if unit else "")


def _to_float(value: Any, path: str, meta: Mapping[str, Any]) -> float:
    expected = _expected_phrase("a number", meta)
    number = _numeric(value, path, meta, expected)
    _check_bounds(number, number, path, meta, expected)
    return number


def _to_int(value: Any, path: str, meta: Mapping[str, Any]) -> int:
    expected = _expected_phrase("an integer", meta)
    if isinstance(value, bool):
        raise ConfigError(path, f"expected {expected}, got {_describe_value(value)}")
    if isinstance(value, int):
        integer = value
    else:
        number = _numeric(value, path, meta, expected)
        if not number.is_integer():
            raise ConfigError(path, f"expected {expected}, got {number!r}", "use a whole number")
        integer = int(number)
    _check_bounds(float(integer), integer, path, meta, expected)
    return integer


def _to_str(value: Any, path: str) -> str:
    if isinstance(value, str):
        return value
    hint = f"quote it: '{value}'" if isinstance(value, bool | int | float) else ""
    raise ConfigError(path, f"expected a string, got {_describe_value(value)}", hint)


def _to_list(item_type: Any, value: Any, path: str, meta: Mapping[str, Any]) -> list[Any]:
    if value is None and dataclasses.is_dataclass(item_type):
        return []
    length = meta.get("length")
    is_matrix = get_origin(item_type) is list
    if not isinstance(value, list):
        raise ConfigError(
            path, f"expected {_type_phrase(list[item_type], meta)}, got {_describe_value(value)}"
        )
    if length is not None and len(value) != length:
        if is_matrix:
            message = f"expected a {length}x{length} matrix ({length} rows), got {len(value)} rows"
            hint = f"give {length} rows of {length} numbers"
        else:
            message = f"expected {length} numbers, got {len(value)}"
            hint = "write [" + ", ".join(["..."] * length) + "]"
        raise ConfigError(path, message, hint)
    return [_convert(item_type, item, _join_index(path, i), meta) for i, item in enumerate(value)]


def _to_dict(
    key_type: Any, value_type: Any, value: Any, path: str, meta: Mapping[str, Any]
) -> dict[Any, Any]:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(
            path, f"expected a mapping, got {_describe_value(value)}", "write `key: value` entries"
        )
    result: dict[Any, Any] = {}
    for raw_key, item in value.items():
        key = _to_dict_key(key_type, raw_key, path)
        if key in result:
            raise ConfigError(_join_key(path, raw_key), f"key {key!r} is given twice")
        result[key] = _convert(value_type, item, _join_key(path, key), meta)
    return result


def _to_dict_key(key_type: Any, raw_key: Any, path: str) -> Any:
    if key_type is int:
        if isinstance(raw_key, int) and not isinstance(raw_key, bool):
            return raw_key
        if isinstance(raw_key, str) and re.fullmatch(r"\s*[-+]?[0-9]+\s*", raw_key):
            return int(raw_key)
        raise ConfigError(
            _join_key(path, raw_key), f"expected an integer key, got {_describe_value(raw_key)}"
        )
    if isinstance(raw_key, str):
        return raw_key
    raise ConfigError(
        _join_key(path, raw_key),
        f"expected a name (string) as key, got {_describe_value(raw_key)}",
        "quote the key",
    )


# --------------------------------------------------------------------------------------
# Cross-field validation
# --------------------------------------------------------------------------------------


def segment_end_name(seg: SegmentConfig) -> str:
    """Name of a segment's end node: ``end_name`` or ``<segment name>_end``."""
    return seg.end_name if seg.end_name is not None else f"{seg.name}_end"


def node_names_of(cfg: ModelConfig) -> list[str]:
    """Named nodes in creation order: the root, then per segment its named intermediate nodes
    (increasing index) and its end node.  Unnamed intermediate nodes are not listed."""
    names = [cfg.structure.root.name]
    for seg in cfg.structure.segments:
        names += [seg.node_names[i] for i in sorted(seg.node_names) if i < seg.n_elements]
        names.append(segment_end_name(seg))
    return names


def _did_you_mean(name: str, known: Sequence[str], kind: str) -> str:
    """Hint for an unknown reference: the closest known name, else the known names of that kind."""
    close = difflib.get_close_matches(name, list(known), n=1)
    if close:
        return f"did you mean '{close[0]}'?"
    if not known:
        return f"no {kind}s are defined"
    shown = ", ".join(f"'{k}'" for k in list(known)[:12])
    return f"use one of {shown}" + (", ..." if len(known) > 12 else "")


def _check_square_matrix(matrix: np.ndarray, path: str, *, definite: bool) -> None:
    """Symmetric to SYMMETRY_RTOL (relative to max |entry|) and positive (semi)definite."""
    scale = float(np.max(np.abs(matrix))) if matrix.size else 0.0
    asymmetry = np.abs(matrix - matrix.T)
    if asymmetry.max(initial=0.0) > SYMMETRY_RTOL * scale:
        i, j = np.unravel_index(int(np.argmax(asymmetry)), asymmetry.shape)
        raise ConfigError(
            path,
            f"matrix is not symmetric: [{i}][{j}] = {matrix[i, j]:g} but [{j}][{i}] = {matrix[j, i]:g}",
            "make it symmetric",
        )
    eigenvalues = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
    smallest = float(eigenvalues.min(initial=np.inf))
    if definite and not (smallest > 0.0 and scale > 0.0):
        raise ConfigError(
            path,
            f"matrix is not positive definite (smallest eigenvalue {smallest:.6g})",
            "check signs and couplings",
        )
    if not definite and smallest < -SYMMETRY_RTOL * scale:
        raise ConfigError(
            path, f"matrix is not positive semi-definite (smallest eigenvalue {smallest:.6g})", "check signs"
        )


def _check_section_inertia(section: SectionConfig, path: str) -> None:
    """Sectional mass matrix positive semi-definite (:mod:`vfapipe.config.physical`)."""
    from vfapipe.config.physical import section_inertia_violation

    reason = section_inertia_violation(section.mass_per_length, section.inertia_per_length, section.cg_offset)
    if reason is not None:
        raise ConfigError(f"{path}.inertia_per_length", reason, "raise the inertia or check cg_offset")


def _check_section(section: SectionConfig, path: str) -> None:
    """Six constants or exactly one SPD 6x6 matrix (SectionConfig docstring); admissible inertia."""
    _check_section_inertia(section, path)
    given = [name for name in SECTION_CONSTANTS if getattr(section, name) is not None]
    matrices = [name for name in SECTION_MATRICES if getattr(section, name) is not None]
    if len(matrices) == 2:
        raise ConfigError(
            f"{path}.compliance_matrix", "give stiffness_matrix or compliance_matrix, not both", "remove one"
        )
    if matrices and given:
        raise ConfigError(
            f"{path}.{given[0]}",
            f"give either EA..EI3 or {matrices[0]}, not both",
            f"remove {', '.join(given)} or {matrices[0]}",
        )
    if not matrices:
        missing = [name for name in SECTION_CONSTANTS if name not in given]
        if missing:
            raise ConfigError(
                f"{path}.{missing[0]}",
                f"the section stiffness is incomplete, missing {', '.join(missing)}",
                "give all six of EA, GA2, GA3, GJ, EI2, EI3, or a 6x6 stiffness_matrix/compliance_matrix",
            )
        return
    matrix = np.asarray(getattr(section, matrices[0]), dtype=float)
    if matrix.shape != (6, 6):
        raise ConfigError(f"{path}.{matrices[0]}", f"expected a 6x6 matrix, got shape {matrix.shape}")
    _check_square_matrix(matrix, f"{path}.{matrices[0]}", definite=True)


def _start_direction(seg: SegmentConfig) -> np.ndarray | None:
    """Unit start direction from ``direction`` or the dihedral/sweep angles (None for ``end``)."""
    if seg.direction is not None:
        vector = np.asarray(seg.direction, dtype=float)
    elif seg.side is not None:
        dihedral, sweep = np.deg2rad(seg.dihedral_deg or 0.0), np.deg2rad(seg.sweep_deg or 0.0)
        sign = 1.0 if seg.side == "right" else -1.0
        vector = np.array(
            [sign * np.cos(dihedral) * np.cos(sweep), -np.cos(dihedral) * np.sin(sweep), np.sin(dihedral)]
        )
    else:
        return None
    return vector / np.linalg.norm(vector)


def _check_geometry(seg: SegmentConfig, path: str) -> None:
    """Exactly one direction specification, consistent length/arc data (SegmentConfig docstring)."""
    angle_keys = [key for key in ("dihedral_deg", "sweep_deg", "side") if getattr(seg, key) is not None]
    uses_angles = bool(angle_keys)
    ways = [("direction", "direction")] if seg.direction is not None else []
    ways += [("end", "end")] if seg.end is not None else []
    ways += [("dihedral_deg/sweep_deg with side", angle_keys[0])] if uses_angles else []
    if not ways:
        raise ConfigError(
            f"{path}.direction",
            "the segment direction is not given",
            "give one of direction: [x, y, z], end: [x, y, z], or dihedral_deg/sweep_deg with side",
        )
    if len(ways) > 1:
        raise ConfigError(
            f"{path}.{ways[1][1]}",
            f"the direction is given twice ({' and '.join(label for label, _ in ways)})",
            f"keep only {ways[0][0]}",
        )
    if uses_angles and seg.side is None:
        raise ConfigError(
            f"{path}.side", "dihedral_deg/sweep_deg need side: right or left", "add side: right"
        )
    if seg.direction is not None and float(np.linalg.norm(seg.direction)) == 0.0:
        raise ConfigError(
            f"{path}.direction", "the direction vector is zero", "e.g. direction: [1.0, 0.0, 0.0]"
        )
    if seg.arc is not None:
        if seg.length is not None:
            raise ConfigError(
                f"{path}.length", "an arc's length is radius*angle, do not give length", "remove length"
            )
        if seg.end is not None:
            raise ConfigError(
                f"{path}.end", "an arc cannot be given by its end point", "give direction (the start tangent)"
            )
        axis = np.asarray(seg.arc.axis, dtype=float)
        axis_norm = float(np.linalg.norm(axis))
        if axis_norm == 0.0:
            raise ConfigError(f"{path}.arc.axis", "the arc axis is zero", "e.g. axis: [0.0, 0.0, 1.0]")
        tangent = _start_direction(seg)
        if tangent is not None and np.linalg.norm(np.cross(tangent, axis / axis_norm)) < 1e-9:
            raise ConfigError(
                f"{path}.arc.axis",
                "the arc axis is parallel to the start direction",
                "use an axis normal to it",
            )
    elif seg.end is not None:
        if seg.length is not None:
            raise ConfigError(f"{path}.length", "length is implied by end, do not give both", "remove length")
    elif seg.length is None:
        raise ConfigError(
            f"{path}.length", "missing length (required unless end or arc is given)", "add length: <metres>"
        )


def _check_node_name_indices(seg: SegmentConfig, path: str) -> None:
    for index, name in seg.node_names.items():
        if not 1 <= index <= seg.n_elements:
            raise ConfigError(
                f"{path}.node_names.{index}",
                f"node index {index} is outside 1..{seg.n_elements} (n_elements)",
                "index nodes along the segment from 1; the end node is n_elements",
            )
        if index == seg.n_elements and name != segment_end_name(seg):
            raise ConfigError(
                f"{path}.node_names.{index}",
                f"index {index} is the end node, already named '{segment_end_name(seg)}'",
                "name the end node with end_name",
            )


def _check_load_history(history, path: str) -> None:
    """Ramp and pulse need a duration; a table needs >= 2 increasing times and one factor per time."""
    if history.kind in ("ramp", "one_minus_cos") and history.duration_s <= 0.0:
        raise ConfigError(f"{path}.duration_s", f"a '{history.kind}' history needs duration_s > 0", "e.g. 0.1")
    if history.kind == "table":
        times = np.asarray(history.times_s, dtype=float)
        if times.size < 2 or np.any(np.diff(times) <= 0.0):
            raise ConfigError(f"{path}.times_s", "a 'table' history needs at least 2 strictly increasing times")
        if len(history.factors) != times.size:
            raise ConfigError(
                f"{path}.factors", f"expected {times.size} factors (one per time), got {len(history.factors)}"
            )


def _check_spring_segment(seg, path: str) -> None:
    """A spring segment has no section, one element and is not rigid; any other segment needs a section."""
    if seg.spring is None:
        raise ConfigError(f"{path}.section", "a segment needs a section (or a spring)", "add section: <name>")
    if seg.section is not None:
        raise ConfigError(f"{path}.section", "a spring segment takes no section", "remove section or spring")
    if seg.n_elements != 1 or seg.rigid:
        raise ConfigError(f"{path}.spring", "a spring segment has n_elements: 1 and is not rigid")


def _check_aerodynamics(cfg: ModelConfig) -> None:
    """aerodynamics.lag_states only with the 'rational' lag model (Jones' has exactly 2)."""
    aero = cfg.aerodynamics
    if aero.model == "jones" and aero.lag_states not in (None, 2):
        raise ConfigError(
            "aerodynamics.lag_states",
            f"model 'jones' has 2 lag states, got lag_states = {aero.lag_states}",
            "set aerodynamics.model=rational for more states, or remove lag_states",
        )


def validate_model(cfg: ModelConfig) -> None:
    """Cross-field checks of a converted config; raises ConfigError with the YAML path."""
    structure = cfg.structure
    if not cfg.name.strip() or re.search(r"[\\/]", cfg.name):
        raise ConfigError(
            "name", f"the case name {cfg.name!r} must be non-empty without slashes", "e.g. name: hale"
        )
    for name, section in structure.sections.items():
        _check_section(section, f"structure.sections.{name}")
    _check_aerodynamics(cfg)
    if not structure.segments:
        raise ConfigError("structure.segments", "at least one segment is required")

    root_name = structure.root.name
    node_owner: dict[str, str] = {root_name: "structure.root.name"}
    segment_owner: dict[str, str] = {}
    flap_owner: dict[str, str] = {}
    for i, seg in enumerate(structure.segments):
        path = f"structure.segments[{i}]"
        if not seg.name.strip():
            raise ConfigError(f"{path}.name", "the segment name is empty")
        if seg.name in segment_owner:
            raise ConfigError(
                f"{path}.name",
                f"duplicate segment name '{seg.name}' (also {segment_owner[seg.name]})",
                "rename it",
            )
        segment_owner[seg.name] = path
        if seg.start not in node_owner:
            raise ConfigError(
                f"{path}.start",
                f"node '{seg.start}' is not defined before this segment",
                _did_you_mean(seg.start, list(node_owner), "node")
                + " (start at the root or a node of an earlier segment)",
            )
        _check_geometry(seg, path)
        _check_node_name_indices(seg, path)
        if seg.spring is not None or seg.section is None:
            _check_spring_segment(seg, path)
        elif isinstance(seg.section, str):
            if seg.section not in structure.sections:
                raise ConfigError(
                    f"{path}.section",
                    f"unknown section '{seg.section}'",
                    _did_you_mean(seg.section, list(structure.sections), "section")
                    + " (define it under structure.sections)",
                )
        else:
            _check_section(seg.section, f"{path}.section")
        new_nodes = [
            (seg.node_names[k], f"{path}.node_names.{k}")
            for k in sorted(seg.node_names)
            if k < seg.n_elements
        ]
        new_nodes.append((segment_end_name(seg), f"{path}.end_name"))
        for node_name, node_path in new_nodes:
            if not node_name.strip():
                raise ConfigError(node_path, "the node name is empty")
            if node_name in node_owner:
                raise ConfigError(
                    node_path,
                    f"node name '{node_name}' is already used by {node_owner[node_name]}",
                    "rename it",
                )
            node_owner[node_name] = node_path
        if seg.aero is not None and seg.aero.flap is not None:
            flap = seg.aero.flap.name
            if flap in flap_owner:
                raise ConfigError(
                    f"{path}.aero.flap.name",
                    f"duplicate flap name '{flap}' (also {flap_owner[flap]})",
                    "rename it",
                )
            flap_owner[flap] = f"{path}.aero.flap.name"

    nodes = list(node_owner)
    boundary = structure.boundary
    if boundary.node is not None and boundary.node not in node_owner:
        raise ConfigError(
            "structure.boundary.node",
            f"unknown node '{boundary.node}'",
            _did_you_mean(boundary.node, nodes, "node"),
        )
    if boundary.kind == "free" and all(seg.rigid for seg in structure.segments):
        raise ConfigError(
            "structure.segments",
            "a free structure needs at least one flexible segment",
            "set rigid: false on one",
        )
    for name, mass in cfg.masses.items():
        if mass.node not in node_owner:
            raise ConfigError(
                f"masses.{name}.node", f"unknown node '{mass.node}'", _did_you_mean(mass.node, nodes, "node")
            )
        inertia = np.asarray(mass.inertia_kgm2, dtype=float)
        if inertia.ndim == 1 and np.any(inertia < 0.0):
            raise ConfigError(
                f"masses.{name}.inertia_kgm2", "principal inertias must be >= 0", "check the signs"
            )
        if inertia.ndim == 2:
            _check_square_matrix(inertia, f"masses.{name}.inertia_kgm2", definite=False)
    for i, load in enumerate(cfg.loads):
        if load.history is not None:
            _check_load_history(load.history, f"loads[{i}].history")
        if load.node not in node_owner:
            raise ConfigError(
                f"loads[{i}].node", f"unknown node '{load.node}'", _did_you_mean(load.node, nodes, "node")
            )
    for name, engine in cfg.engines.items():
        if engine.node not in node_owner:
            raise ConfigError(
                f"engines.{name}.node",
                f"unknown node '{engine.node}'",
                _did_you_mean(engine.node, nodes, "node"),
            )
        if engine.direction is not None and float(np.linalg.norm(engine.direction)) == 0.0:
            raise ConfigError(
                f"engines.{name}.direction", "the thrust direction is zero", "e.g. [0.0, 1.0, 0.0]"
            )
    for name, channel in cfg.inputs.items():
        path = f"inputs.{name}"
        for flap in channel.flaps:
            if flap not in flap_owner:
                raise ConfigError(
                    f"{path}.flaps.{flap}",
                    f"unknown flap '{flap}'",
                    _did_you_mean(flap, list(flap_owner), "flap"),
                )
        for engine_name in channel.engines:
            if engine_name not in cfg.engines:
                raise ConfigError(
                    f"{path}.engines.{engine_name}",
                    f"unknown engine '{engine_name}'",
                    _did_you_mean(engine_name, list(cfg.engines), "engine"),
                )
        if not channel.flaps and not channel.engines:
            raise ConfigError(
                path, "the input channel drives no flap and no engine", "add flaps: or engines:"
            )
        if channel.unit == "rad" and channel.engines:
            raise ConfigError(
                f"{path}.engines", "a 'rad' channel drives flaps only", "use a separate unit: N channel"
            )
        if channel.unit == "N" and channel.flaps:
            raise ConfigError(
                f"{path}.flaps", "an 'N' channel drives engines only", "use a separate unit: rad channel"
            )


# --------------------------------------------------------------------------------------
# Plain dicts for hashing
# --------------------------------------------------------------------------------------


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(item) for item in value]
    return value


def config_section_dict(cfg: ModelConfig, *names: str) -> dict[str, Any]:
    """Plain JSON-able dict of the selected top-level sections (all when none given), for cache keys."""
    valid = [f.name for f in dataclasses.fields(cfg)]
    unknown = [name for name in names if name not in valid]
    if unknown:
        raise ValueError(f"unknown config section(s) {unknown}; valid: {valid}")
    return {name: _plain(getattr(cfg, name)) for name in (names or valid)}
