"""Flat vectors of named entries: a layout names and sizes a vector's entries in order.

A layer-free helper (like :mod:`phasewalk.buffered`) for any NLP or generated Function that
takes or gives one flat vector. The trajectory layer's are named this way: Algorithm 2's
parameter vector p (:data:`~phasewalk.trajectory.algorithm2_nlp.PARAMETERS`), its evaluation
(:data:`~phasewalk.trajectory.algorithm2_nlp.EVALUATION`) and a chain of steps' inputs and
outputs (:data:`~phasewalk.trajectory.chain.STEP_INPUTS`,
:data:`~phasewalk.trajectory.chain.TAIL_INPUTS`,
:data:`~phasewalk.trajectory.chain.STEP_OUTPUTS`). :func:`unpack` splits a vector (numpy, or
CasADi SX/MX while a Function is built) by its layout, :func:`pack` joins named entries into
one, :func:`entries` is where one entry lives.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeAlias, TypeVar

import casadi as ca
import numpy as np

from phasewalk.exceptions import ProblemError

__all__ = ["Layout", "entries", "layout_size", "pack", "unpack"]

Layout: TypeAlias = tuple[tuple[str, int], ...]
"""Names and sizes of a flat vector's entries, in order."""

_Vector = TypeVar("_Vector", np.ndarray, ca.SX, ca.MX)


def layout_size(layout: Layout) -> int:
    """Number of entries of a vector of this layout."""
    return sum(n for _, n in layout)


def entries(layout: Layout, name: str) -> slice:
    """Where the entry ``name`` lives in a vector of this layout.

    Raises:
        ValueError: If the layout has no entry ``name``.
    """
    names = [n for n, _ in layout]
    i = sum(n for _, n in layout[:names.index(name)])
    return slice(i, i + layout[names.index(name)][1])


def unpack(layout: Layout, vector: _Vector, start: int = 0) -> dict[str, _Vector]:
    """The named entries of ``vector[start:start + layout_size(layout)]`` (numpy views, or
    SX/MX slices), by ``layout``."""
    named, i = {}, start
    for name, size in layout:
        named[name] = vector[i:i + size]
        i += size
    return named


def pack(layout: Layout, values: Mapping[str, Any], what: str) -> np.ndarray:
    """Join named entries into one vector of ``layout`` (each entry flattened to floats).

    Args:
        layout: The vector's layout.
        values: Each entry by name (scalars and arrays of the entry's size).
        what: What the vector is, to name a bad entry (e.g. ``Algorithm2.parameters``).

    Raises:
        ProblemError: If an entry is missing or has the wrong size.
    """
    parts = []
    for name, size in layout:
        if name not in values:
            raise ProblemError(f"{what} {name}", None, f"must be given ({size} entries)")
        v = np.atleast_1d(np.asarray(values[name], dtype=float)).ravel()
        if v.size != size:
            raise ProblemError(f"{what} {name}", v.tolist(), f"must have {size} entries")
        parts.append(v)
    return np.concatenate(parts)
