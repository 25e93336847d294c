"""Flat vectors of named entries: a layout names and sizes a vector's entries in order.

A layer-free helper (like :mod:`phasewalk.buffered`) for any NLP or generated Function that
takes or gives one flat vector. The trajectory layer's are named this way: Algorithm 2's
parameter vector p (:data:`~phasewalk.trajectory.algorithm2_nlp.PARAMETERS`), its evaluation
(:data:`~phasewalk.trajectory.algorithm2_nlp.EVALUATION`) and a chain of steps' inputs and
outputs (:data:`~phasewalk.trajectory.chain.STEP_INPUTS`,
:data:`~phasewalk.trajectory.chain.TAIL_INPUTS`,
:data:`~phasewalk.trajectory.chain.STEP_OUTPUTS`). :func:`unpack` splits a vector (numpy, or
CasADi SX/MX while a Function is built) by its layout, :func:`pack` joins named entries into
one, :class:`Packer` writes them into a vector it is given (:func:`pack`'s one home),
:func:`entries` is where one entry lives.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, TypeAlias, TypeVar

import casadi as ca
import numpy as np

from phasewalk.exceptions import ProblemError

__all__ = ["Layout", "Packer", "entries", "layout_names", "layout_size", "pack", "unpack"]

Layout: TypeAlias = tuple[tuple[str, int], ...]
"""Names and sizes of a flat vector's entries, in order."""

_Vector = TypeVar("_Vector", np.ndarray, ca.SX, ca.MX)


def layout_size(layout: Layout) -> int:
    """Number of entries of a vector of this layout."""
    return sum(n for _, n in layout)


def entries(layout: Layout, name: str) -> slice:
    """Where the entry ``name`` lives in a vector of this layout.

    Raises:
        ProblemError: If the layout has no entry ``name``.
    """
    names = [n for n, _ in layout]
    if name not in names:
        raise ProblemError("layout entry", name, "must be one of " + ", ".join(names))
    i = sum(n for _, n in layout[:names.index(name)])
    return slice(i, i + layout[names.index(name)][1])


def unpack(layout: Layout, vector: _Vector, start: int = 0) -> dict[str, _Vector]:
    """The named entries of ``vector[start:start + layout_size(layout)]`` (numpy views, or
    SX/MX slices), by ``layout``.

    Raises:
        ProblemError: If the vector is shorter than ``start + layout_size(layout)`` (it would
            give short or empty entries).
    """
    size = layout_size(layout)
    length = vector.numel() if isinstance(vector, ca.SX | ca.MX | ca.DM) \
        else int(np.shape(vector)[0]) if np.ndim(vector) else 1
    if start < 0 or length < start + size:
        raise ProblemError(f"vector of layout ({layout_names(layout, 4)}) length", length,
                           f"must hold its {size} entries from entry {start} (at least "
                           f"{start + size})")
    named, i = {}, start
    for name, size in layout:
        named[name] = vector[i:i + size]
        i += size
    return named


class Packer:
    """Writes named entries into a vector of one layout: where :func:`pack` packs, and the
    path that packs many times (a re-plan's chain inputs) writes into a buffer it keeps
    (:meth:`into`) instead of joining new arrays.

    Args:
        layout: The vector's layout.
        what: What the vector is, to name a bad entry (e.g. ``chain inputs``).
    """

    __slots__ = ("_slots", "layout", "size", "what")

    def __init__(self, layout: Layout, what: str) -> None:
        self.layout, self.what = layout, what
        slots, i = [], 0
        for name, n in layout:
            slots.append((name, i, i + n, n))
            i += n
        self._slots = tuple(slots)
        self.size = i

    def __call__(self, values: Mapping[str, Any]) -> np.ndarray:
        """A new vector of the entries ``values`` (see :meth:`into`)."""
        return self.into(np.empty(self.size), values)

    def into(self, out: np.ndarray, values: Mapping[str, Any], start: int = 0) -> np.ndarray:
        """Write the entries ``values`` (each flattened to floats, row-major) into
        ``out[start:start + size]``; returns ``out``.

        Raises:
            ProblemError: If an entry is missing or has the wrong size, or ``out`` (a 1-D
                float array) is too short.
        """
        if out.ndim != 1 or out.dtype != np.float64 or start < 0 or \
                out.shape[0] < start + self.size:
            raise ProblemError(f"{self.what} buffer", f"{out.dtype} {out.shape}",
                               f"must be a 1-D float64 array of at least {start + self.size} "
                               "entries")
        for name, a, b, n in self._slots:
            v = values.get(name, _MISSING)
            if v is _MISSING:
                raise ProblemError(f"{self.what} {name}", None, f"must be given ({n} entries)")
            if n == 1 and type(v) in (float, int):  # noqa: E721 - exact types: the fast path
                out[start + a] = v
                continue
            v = np.asarray(v, dtype=float)
            if v.size != n:
                raise ProblemError(f"{self.what} {name}", np.atleast_1d(v).ravel().tolist(),
                                   f"must have {n} entries")
            out[start + a:start + b] = v.ravel()
        return out


def pack(layout: Layout, values: Mapping[str, Any], what: str) -> np.ndarray:
    """Join named entries into one vector of ``layout`` (each entry flattened to floats).

    Args:
        layout: The vector's layout.
        values: Each entry by name (scalars and arrays of the entry's size).
        what: What the vector is, to name a bad entry (e.g. ``Algorithm2.parameters``).

    Raises:
        ProblemError: If an entry is missing or has the wrong size.
    """
    return Packer(layout, what)(values)


_MISSING = object()


def layout_names(layout: Layout, most: int | None = None) -> str:
    """A layout's entry names, comma-separated, for messages.

    Args:
        layout: The layout.
        most: Name at most this many, then "…"; None: all.

    Returns:
        The names, e.g. ``"x, y, …"``.
    """
    names = [n for n, _ in layout]
    if most is None or len(names) <= most:
        return ", ".join(names)
    return ", ".join([*names[:most], "…"])
