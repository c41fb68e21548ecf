"""Dataclass <-> plain dict with strict keys, so a typo in a config file is an error."""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

T = TypeVar("T")


def to_plain_dict(config: Any) -> dict[str, Any]:
    """Return the fields of a dataclass as a dict of plain values (tuples become lists)."""
    out: dict[str, Any] = {}
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        if dataclasses.is_dataclass(value):
            value = to_plain_dict(value)
        elif isinstance(value, tuple):
            value = list(value)
        out[field.name] = value
    return out


def from_plain_dict(
    cls: type[T], values: dict[str, Any], nested: dict[str, type] | None = None
) -> T:
    """Build ``cls`` from ``values``; unknown keys raise a ``ValueError`` naming them.

    ``nested`` maps field names to dataclass types that are themselves given as dicts; list
    values of tuple-typed fields are turned back into tuples.
    """
    if not isinstance(values, dict):
        raise ValueError(f"{cls.__name__}: expected a mapping, got {type(values).__name__}")
    names = {field.name: field for field in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(names))
    if unknown:
        raise ValueError(f"unknown {cls.__name__} keys: {', '.join(unknown)}")
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        if nested and key in nested and isinstance(value, dict):
            value = nested[key].from_dict(value)
        elif isinstance(value, list) and isinstance(getattr(cls, key, None), tuple):
            value = tuple(value)
        kwargs[key] = value
    return cls(**kwargs)
