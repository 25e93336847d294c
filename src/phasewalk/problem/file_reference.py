"""The problem-file reference as Markdown: every key, its type, unit, default and range.

Read off the dataclasses' fields, metadata and docstrings; the README embeds it.
"""

from __future__ import annotations

import dataclasses
import enum
import types
import typing
from typing import Any

from phasewalk.problem.document import _SKIP_IN_FILE, Problem
from phasewalk.problem.fields import _range_text

__all__ = ["reference_table"]


def _type_name(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return _type_name(next(a for a in args if a is not type(None))) + " (optional)"
    if origin is tuple:
        return f"list of {_type_name(args[0])}"
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return " \\| ".join(f'"{m.value}"' for m in hint)
    return getattr(hint, "__name__", str(hint))


def _attribute_docs(cls: type) -> dict[str, str]:
    """The ``Attributes:`` descriptions of a Google-style class docstring, one line each."""
    lines = (cls.__doc__ or "").split("Attributes:", 1)[-1].splitlines()
    docs: dict[str, str] = {}
    current = ""
    for line in lines:
        stripped = line.strip()
        if not stripped:
            continue
        head, sep, rest = stripped.partition(": ")
        if sep and head.isidentifier() and line.startswith(" " * 8) and \
                not line.startswith(" " * 12):
            current = head
            docs[current] = rest.strip()
        elif current:
            docs[current] += " " + stripped
    return docs


def reference_table() -> str:
    """The problem-file reference as Markdown: every key, its type, unit, default and range.

    The README embeds this table; a test keeps the two identical.
    """
    rows = ["| key | meaning | type | unit | default | allowed |", "|---|---|---|---|---|---|"]
    sections: list[tuple[str, type]] = [("", Problem)]
    hints_p = typing.get_type_hints(Problem)
    for f in dataclasses.fields(Problem):
        hint = hints_p[f.name]
        inner = next((a for a in typing.get_args(hint) if dataclasses.is_dataclass(a)), hint)
        if typing.get_origin(hint) is tuple and dataclasses.is_dataclass(inner):
            sections.append((f"[[{f.name}]]", inner))
        elif dataclasses.is_dataclass(inner):
            sections.append((f"[{f.name}]", inner))
    for prefix, cls in sections:
        hints = typing.get_type_hints(cls)
        docs = _attribute_docs(cls)
        for f in dataclasses.fields(cls):
            if f.name in _SKIP_IN_FILE:
                continue
            hint = hints[f.name]
            if prefix == "" and (dataclasses.is_dataclass(hint) or f.name in ("steps", "push")):
                continue
            meta = f.metadata
            if f.default is dataclasses.MISSING:
                default = "required"
            elif isinstance(f.default, enum.Enum):
                default = f'"{f.default.value}"'
            elif isinstance(f.default, tuple):
                default = "[" + ", ".join(f"{v:g}" for v in f.default) + "]" if f.default else "[]"
            elif f.default is None:
                default = "none"
            elif isinstance(f.default, float):
                default = f"{f.default:g}"
            elif isinstance(f.default, bool):
                default = "true" if f.default else "false"
            else:
                default = repr(f.default).replace("'", '"')
            allowed = _range_text(dict(meta)) if hint in (float, int) or (
                typing.get_origin(hint) is tuple and typing.get_args(hint)[0] in (float, int)
            ) else ""
            allowed = allowed.replace("must be ", "").replace("a finite number", "finite")
            allowed = allowed.split(" [")[0]
            if meta.get("length"):
                allowed = f"{meta['length']} entries" + (f", each {allowed}" if allowed else "")
            key = f"{prefix} {f.name}".strip()
            meaning = docs.get(f.name, "").split(" [")[0].replace("|", "\\|")
            rows.append(f"| `{key}` | {meaning} | {_type_name(hint)} | "
                        f"{meta.get('unit', '') or '-'} | {default} | {allowed or '-'} |")
    return "\n".join(rows)
