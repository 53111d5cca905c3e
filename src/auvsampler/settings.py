"""Settings tables as dataclasses whose fields say everything about their keys.

Every table of a mission file (``[grid]``, ``[gp]``, ``[communication]``, ...) is a dataclass;
each of its keys is one field declared with :func:`setting`: the field's name is the key, its
type annotation the type a value must have, its default the key's fallback, and the metadata its
bounds, choices, unit and meaning. :func:`read_settings` reads a parsed TOML table into the
dataclass (unknown keys, missing required keys and bad values raise :class:`ConfigError` naming
``table.key``), :func:`check_settings` validates an instance built in code the same way,
:func:`settings_dict` writes it back, and :func:`unit_of`, :func:`kind_of` and
:func:`bounds_of` describe a key for the configuration reference. A new key is one field.

Values are checked by type: ``bool`` true or false, ``int`` a whole number, ``float`` a number
(finite unless ``allow_inf``; ints are taken as floats), ``str`` a string (one of ``choices``),
``tuple[...]`` a list of that length and element type, ``dict`` a table, a settings dataclass a
table read by its own fields, ``X | None`` also left unset. A key whose value is more than that
names a ``parse`` function that takes the value and the key's dotted name.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import operator
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass
from functools import cache
from typing import Any


class ConfigError(ValueError):
    """A mission file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Key:
    """What a settings field says about its key beyond its name, type and default."""

    doc: str
    minimum: float | None = None
    """Values below are refused (``>=``)."""
    maximum: float | None = None
    """Values above are refused (``<=``)."""
    above: float | None = None
    """Values at or below are refused (``>``)."""
    allow_inf: bool = False
    choices: tuple[str, ...] | None = None
    parse: Callable[[Any, str], Any] | None = None
    """Reads a value the type alone cannot check: ``parse(value, dotted_name)``."""
    unit: str | None = None
    """The unit shown in the reference; by default read from the name's suffix."""
    kind: str | None = None
    """The type shown in the reference; by default read from the annotation."""
    default_doc: str | None = None
    """The default shown in the reference when it is not a constant (``the grid's depth_m``)."""
    key: str | None = None
    """The key in the file when it is not the field's name."""
    written: bool = True
    """Whether the resolved configuration writes it."""
    omit_default: bool = False
    """The resolved configuration writes it only when it is not the default."""


def setting(default: Any = MISSING, *, doc: str, default_factory: Any = MISSING,
            minimum: float | None = None, maximum: float | None = None,
            above: float | None = None, allow_inf: bool = False,
            choices: tuple[str, ...] | None = None,
            parse: Callable[[Any, str], Any] | None = None, unit: str | None = None,
            kind: str | None = None, default_doc: str | None = None, key: str | None = None,
            written: bool = True, omit_default: bool = False, repr: bool = True) -> Any:
    """A dataclass field that is one key of a settings table (no default: the key is
    required)."""
    meta = {"setting": Key(doc=" ".join(doc.split()), minimum=minimum, maximum=maximum,
                           above=above, allow_inf=allow_inf, choices=choices, parse=parse,
                           unit=unit, kind=kind, default_doc=default_doc, key=key,
                           written=written, omit_default=omit_default)}
    if default_factory is not MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta, repr=repr)
    return dataclasses.field(default=default, metadata=meta, repr=repr)


@dataclass(frozen=True)
class SettingField:
    """One key of a settings table: its field, its key in the file, its type and metadata."""

    name: str
    key: str
    type: Any
    meta: Key
    field: dataclasses.Field[Any]

    @property
    def required(self) -> bool:
        return self.field.default is MISSING and self.field.default_factory is MISSING

    def default(self) -> Any:
        if self.field.default_factory is not MISSING:
            return self.field.default_factory()
        return None if self.field.default is MISSING else self.field.default


@cache
def setting_fields(cls: type) -> tuple[SettingField, ...]:
    """The keys of a settings dataclass, in the order of its fields (a field declared without
    :func:`setting` is a key too, checked by its type alone and without a meaning, which the
    configuration reference's test asks for)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        meta = f.metadata.get("setting") or Key(doc="")
        out.append(SettingField(f.name, meta.key or f.name, hints[f.name], meta, f))
    return tuple(out)


def table_keys(cls: type) -> frozenset[str]:
    """The keys a table of ``cls`` takes."""
    return frozenset(s.key for s in setting_fields(cls))


def is_settings(cls: Any) -> bool:
    return isinstance(cls, type) and dataclasses.is_dataclass(cls) and bool(setting_fields(cls))


def unknown_keys_error(prefix: str, unknown: list[str], known: frozenset[str]) -> ConfigError:
    names = ", ".join(f"{prefix}.{k}" if prefix else k for k in sorted(unknown))
    return ConfigError(f"unknown key{'s' if len(unknown) > 1 else ''} {names} "
                       f"(known keys: {', '.join(sorted(known))})")


def read_settings(cls: type, table: Any, prefix: str,
                  defaults: Mapping[str, Any] | None = None) -> Any:
    """``cls`` from a parsed table: every key checked, keys left out take their default (or
    ``defaults[field name]``, a default that depends on other tables)."""
    if table is None:
        table = {}
    if not isinstance(table, Mapping):
        raise ConfigError(f"{prefix} must be a table, got {table!r}")
    known = table_keys(cls)
    unknown = [k for k in table if k not in known]
    if unknown:
        raise unknown_keys_error(prefix, unknown, known)
    values = {}
    for s in setting_fields(cls):
        name = f"{prefix}.{s.key}" if prefix else s.key
        if s.key in table:
            values[s.name] = check_value(s, table[s.key], name)
        elif defaults is not None and s.name in defaults:
            values[s.name] = defaults[s.name]
        elif s.required:
            raise ConfigError(f"{name} is missing")
    return cls(**values)


def check_settings(obj: Any, prefix: str) -> None:
    """Validate (and normalise: ints of float keys become floats, lists tuples) the settings of
    a dataclass instance in place; raises :class:`ConfigError` naming the first bad key."""
    cls: type = type(obj)
    for s in setting_fields(cls):
        name = f"{prefix}.{s.key}" if prefix else s.key
        value = getattr(obj, s.name)
        checked = check_value(s, value, name)
        if checked is not value:
            object.__setattr__(obj, s.name, checked)


def check_value(s: SettingField, value: Any, name: str) -> Any:
    """One key's value checked against its field: the value to keep."""
    if s.meta.parse is not None:
        return s.meta.parse(value, name)
    return _check_typed(s.type, s.meta, value, name)


def _optional(tp: Any) -> tuple[Any, bool]:
    """``X | None`` -> (X, True); anything else (tp, False)."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) < len(typing.get_args(tp)):
            return (args[0] if len(args) == 1 else functools.reduce(operator.or_, args)), True
    return tp, False


def _check_typed(tp: Any, meta: Key, value: Any, name: str) -> Any:
    tp, optional = _optional(tp)
    if value is None:
        if optional:
            return None
        raise ConfigError(f"{name} must be given, got nothing")
    origin = typing.get_origin(tp)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name} must be a whole number, got {value!r}")
        check_bounds(value, meta, name)
        return value
    if tp is float:
        return check_number(value, name, minimum=meta.minimum, maximum=meta.maximum,
                            above=meta.above, allow_inf=meta.allow_inf)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name} must be a string, got {value!r}")
        if meta.choices is not None and value not in meta.choices:
            raise ConfigError(f"{name} must be one of {', '.join(meta.choices)}, got {value!r}")
        return value
    if origin is tuple:
        return _check_tuple(typing.get_args(tp), meta, value, name)
    if tp is dict or origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{name} must be a table, got {value!r}")
        return value
    if is_settings(tp):
        if isinstance(value, tp):
            return value
        return read_settings(tp, value, name)
    raise TypeError(f"{name}: a setting of type {tp!r} needs a parse function")


def _check_tuple(args: tuple[Any, ...], meta: Key, value: Any, name: str) -> tuple[Any, ...]:
    variadic = len(args) == 2 and args[1] is Ellipsis
    element = args[0]
    shape = ("a list" if variadic else
             "a cell [ix, iy]" if args == (int, int) else f"a list of {len(args)}")
    what = "whole numbers" if element is int else "numbers"
    if (not isinstance(value, list | tuple) or (not variadic and len(value) != len(args))
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            or (element is int and not all(isinstance(v, int) for v in value))):
        raise ConfigError(f"{name} must be {shape} of {what}, got {value!r}")
    out = tuple(element(v) for v in value)
    for v in out:
        if element is float and not math.isfinite(v):
            raise ConfigError(f"{name} must be {shape} of finite {what}, got {value!r}")
        check_bounds(v, meta, name)
    return out


def check_number(value: Any, name: str, *, minimum: float | None = None,
                 maximum: float | None = None, above: float | None = None,
                 allow_inf: bool = False) -> float:
    """A number of a settings table or a command line as a float, or :class:`ConfigError`
    naming it: not a bool, not NaN, finite unless ``allow_inf``, within the bounds."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if math.isnan(v) or (math.isinf(v) and not allow_inf):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    check_bounds(v, Key("", minimum=minimum, maximum=maximum, above=above), name)
    return v


def check_bounds(v: float, meta: Key, name: str) -> None:
    if meta.above is not None and not v > meta.above:
        raise ConfigError(f"{name} must be > {meta.above:g}, got {v:g}")
    if meta.minimum is not None and v < meta.minimum:
        raise ConfigError(f"{name} must be >= {meta.minimum:g}, got {v:g}")
    if meta.maximum is not None and v > meta.maximum:
        raise ConfigError(f"{name} must be <= {meta.maximum:g}, got {v:g}")


def settings_dict(obj: Any) -> dict[str, Any]:
    """The keys of a settings instance as a TOML-ready table, in field order: unset (None)
    keys and keys not written left out, tuples as lists, nested tables as tables."""
    out: dict[str, Any] = {}
    cls: type = type(obj)
    for s in setting_fields(cls):
        if not s.meta.written:
            continue
        value = getattr(obj, s.name)
        if value is None or (s.meta.omit_default and value == s.default()):
            continue
        if is_settings(type(value)):
            value = settings_dict(value)
        elif isinstance(value, tuple):
            value = list(value)
        elif isinstance(value, dict):
            value = copy.deepcopy(value)
        out[s.key] = value
    return out


# -- the reference ------------------------------------------------------------------------------

_UNITS = (("_c2_per_s", "C^2/s"), ("_c_per_h", "C/h"), ("_m_s", "m/s"),
          ("_c2", "C^2"), ("_deg", "degrees"), ("_m", "m"), ("_s", "s"), ("_h", "h"),
          ("_c", "C"))


def unit_of(s: SettingField) -> str:
    """A key's unit: its metadata's, else its name's suffix (``range_m``: m), else none."""
    if s.meta.unit is not None:
        return s.meta.unit
    return next((unit for suffix, unit in _UNITS if s.key.endswith(suffix)), "")


def kind_of(s: SettingField) -> str:
    """A key's type in words."""
    if s.meta.kind is not None:
        return s.meta.kind
    tp, optional = _optional(s.type)
    origin = typing.get_origin(tp)
    if s.meta.choices is not None:
        text = " | ".join(f'"{c}"' for c in s.meta.choices)
    elif tp is bool:
        text = "true/false"
    elif tp is int:
        text = "whole number"
    elif tp is float:
        text = "number"
    elif tp is str:
        text = "string"
    elif origin is tuple:
        args = typing.get_args(tp)
        text = ("[ix, iy]" if args == (int, int) else
                "list of numbers" if args[-1] is Ellipsis else f"[{', '.join(['x'] * len(args))}]")
    elif tp is dict or origin is dict or is_settings(tp):
        text = "table"
    else:
        text = str(tp)
    return text


def bounds_of(s: SettingField) -> str:
    m = s.meta
    parts = []
    if m.above is not None:
        parts.append(f"> {m.above:g}")
    if m.minimum is not None:
        parts.append(f">= {m.minimum:g}")
    if m.maximum is not None:
        parts.append(f"<= {m.maximum:g}")
    return ", ".join(parts)

