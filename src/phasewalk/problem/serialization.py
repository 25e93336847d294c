"""The problem file: TOML ↔ dataclasses.

:func:`load_problem` and :func:`dump_problem`, and the dicts shaped like the file. A bad key or
value raises :class:`~phasewalk.exceptions.ProblemError` naming it, with a close match for a
misspelt key.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import os
import tomllib
import types
import typing
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from phasewalk.atomic import write_text_atomic
from phasewalk.exceptions import ProblemError
from phasewalk.problem.document import _SKIP_IN_FILE, Problem

__all__ = ["dump_problem", "load_problem", "problem_from_dict", "problem_to_dict"]


def _convert(hint: Any, value: Any, name: str) -> Any:
    """Turn a TOML value into the type ``hint`` names (lists to tuples, tables to dataclasses)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = next(a for a in args if a is not type(None))
        return _convert(inner, value, name)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(value)
        except ValueError:
            raise ProblemError(name, value, "must be one of "
                               + ", ".join(repr(m.value) for m in hint)) from None
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ProblemError(name, value, f"must be a table [{name}]")
        return _build(hint, value, name)
    if origin is tuple:
        if not isinstance(value, list):
            raise ProblemError(name, value, "must be a list")
        item = (lambda i: f"{name}[k={i + 1}]") if dataclasses.is_dataclass(args[0]) \
            else (lambda i: f"{name}[{i}]")  # steps count from 1; vector entries from 0
        return tuple(_convert(args[0], v, item(i)) for i, v in enumerate(value))
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.name not in _SKIP_IN_FILE]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        where = f"{prefix}.{key}" if prefix else key
        if key not in names:
            near = difflib.get_close_matches(key, names, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ProblemError(where, value, f"unknown key (allowed: {', '.join(names)}){hint}")
        kwargs[key] = _convert(hints[key], value, where)
    try:
        return cls(**kwargs)
    except ProblemError as e:
        raise e.prefixed(prefix) from None
    except TypeError as e:  # a required field is missing
        missing = [f.name for f in dataclasses.fields(cls)
                   if f.default is dataclasses.MISSING and f.name not in kwargs]
        if missing:
            where = f"{prefix}.{missing[0]}" if prefix else missing[0]
            raise ProblemError(where, None, "is required") from None
        raise ProblemError(prefix or "problem", data, str(e)) from None


def problem_from_dict(data: dict[str, Any], base_dir: str | os.PathLike[str] = ".") -> Problem:
    """Build a :class:`Problem` from a dict shaped like the TOML file.

    Args:
        data: The parsed TOML document.
        base_dir: Folder against which relative paths in the problem are resolved.

    Raises:
        ProblemError: Naming the first bad field.
    """
    if "steps" not in data:
        raise ProblemError("steps", None, "is required: at least 2 [[steps]] tables")
    problem = _build(Problem, data, "")
    return dataclasses.replace(problem, base_dir=str(base_dir))


def _check_urdf(problem: Problem) -> None:
    """The robot URDF named by a problem file must exist and have a <robot> root element."""
    path = problem.urdf_path()
    if path is None:
        return
    if not path.is_file():
        raise ProblemError("robot.urdf", problem.robot.urdf,
                           f"does not exist or is not a file (resolved to {path})")
    try:
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError, UnicodeDecodeError) as e:
        raise ProblemError("robot.urdf", problem.robot.urdf, f"is not a URDF ({e})") from None
    if root.tag != "robot":
        raise ProblemError("robot.urdf", problem.robot.urdf,
                           f"is not a URDF: root element <{root.tag}>, expected <robot>")


def load_problem(path: str | os.PathLike[str]) -> Problem:
    """Read a problem TOML file.

    Args:
        path: The file.

    Raises:
        ProblemError: If the file cannot be read, is not TOML, or holds a bad field.
    """
    p = Path(path)
    if not p.is_file():
        raise ProblemError("problem file", str(p), "does not exist or is not a file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ProblemError("problem file", str(p), f"is not valid TOML ({e})") from None
    problem = problem_from_dict(data, base_dir=p.resolve().parent)
    _check_urdf(problem)
    if problem.name == "problem" and "name" not in data:
        problem = dataclasses.replace(problem, name=p.stem)
    return problem


def problem_to_dict(problem: Problem) -> dict[str, Any]:
    """The TOML-shaped dict of a problem (inverse of :func:`problem_from_dict`)."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)
                    if f.name not in _SKIP_IN_FILE and getattr(v, f.name) is not None}
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v

    return conv(problem)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")  # pragma: no cover


def _toml_text(d: dict[str, Any]) -> str:
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))]
    for k, v in d.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines += ["", f"[[{k}]]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def dump_problem(problem: Problem, path: str | os.PathLike[str]) -> None:
    """Write a problem as TOML, atomically (temporary file, then rename)."""
    write_text_atomic(path, _toml_text(problem_to_dict(problem)), "problem file")
