"""Field metadata and validation of the problem's dataclasses.

Each field's unit, documentation and allowed range live in its ``metadata`` (one table, one
loop), and :func:`_validate` checks a dataclass instance against them, raising
:class:`~phasewalk.exceptions.ProblemError` naming the field, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from dataclasses import field
from typing import Any

from phasewalk.exceptions import ProblemError


def _f(default: Any = dataclasses.MISSING, *, unit: str = "", doc: str = "", gt: float | None = None,
       ge: float | None = None, lt: float | None = None, le: float | None = None,
       length: int | None = None, min_length: int | None = None) -> Any:
    """A dataclass field with its unit, documentation and allowed range in ``metadata``."""
    meta = {"unit": unit, "doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le,
            "length": length, "min_length": min_length}
    if isinstance(default, (list, dict)):
        raise TypeError("mutable default")  # pragma: no cover - programming error
    return field(default=default, metadata=meta)


def _range_text(meta: dict[str, Any]) -> str:
    parts = []
    for key, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if meta.get(key) is not None:
            parts.append(f"{op} {meta[key]:g}")
    unit = f" [{meta['unit']}]" if meta.get("unit") else ""
    return ("must be " + " and ".join(parts) + unit) if parts else f"must be a finite number{unit}"


def _check_number(name: str, value: Any, meta: dict[str, Any], kind: type) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(name, value, f"must be a {'whole ' if kind is int else ''}number"
                           + (f" [{meta['unit']}]" if meta.get("unit") else ""))
    if kind is int and not isinstance(value, int):
        raise ProblemError(name, value, "must be a whole number")
    if not math.isfinite(value):
        raise ProblemError(name, value, "must be finite; " + _range_text(meta))
    ok = ((meta.get("gt") is None or value > meta["gt"])
          and (meta.get("ge") is None or value >= meta["ge"])
          and (meta.get("lt") is None or value < meta["lt"])
          and (meta.get("le") is None or value <= meta["le"]))
    if not ok:
        raise ProblemError(name, value, _range_text(meta))


def _validate(obj: Any) -> None:
    """Check every field of a dataclass instance against its type and metadata."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        hint = hints[f.name]
        meta = dict(f.metadata)
        origin = typing.get_origin(hint)
        args = typing.get_args(hint)
        optional = origin in (typing.Union, types.UnionType) and type(None) in args
        if optional:
            if value is None:
                continue
            hint = next(a for a in args if a is not type(None))
            origin, args = typing.get_origin(hint), typing.get_args(hint)
        if hint in (float, int):
            _check_number(f.name, value, meta, hint)
        elif hint is bool:
            if not isinstance(value, bool):
                raise ProblemError(f.name, value, "must be true or false")
        elif hint is str:
            if not isinstance(value, str):
                raise ProblemError(f.name, value, "must be a string")
        elif isinstance(hint, type) and issubclass(hint, enum.Enum):
            if not isinstance(value, hint):
                raise ProblemError(f.name, value,
                                   "must be one of " + ", ".join(repr(m.value) for m in hint))
        elif origin is tuple:
            if not isinstance(value, tuple):
                raise ProblemError(f.name, value, "must be a list")
            n = meta.get("length")
            if n is not None and len(value) != n:
                raise ProblemError(f.name, list(value), f"must have exactly {n} entries")
            if meta.get("min_length") is not None and len(value) < meta["min_length"]:
                raise ProblemError(f.name, list(value) if len(value) < 4 else f"{len(value)} entries",
                                   f"must have at least {meta['min_length']} entries")
            item = args[0]
            for i, v in enumerate(value):
                if item in (float, int):
                    try:
                        _check_number(f"{f.name}[{i}]", v, meta, item)
                    except ProblemError as e:
                        raise ProblemError(e.field, e.value, e.allowed) from None
                elif dataclasses.is_dataclass(item) and not isinstance(v, item):
                    raise ProblemError(f"{f.name}[k={i + 1}]", v,
                                       f"must be a {item.__name__} table")
        elif dataclasses.is_dataclass(hint):
            if not isinstance(value, hint):
                raise ProblemError(f.name, value, f"must be a [{f.name}] table")
