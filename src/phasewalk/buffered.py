"""Calling a CasADi Function through preallocated buffers, for the paths that run many times.

A ``casadi.Function`` called from Python with numpy arguments converts every argument into a
DM and every result back (measured on the re-plan path: 35–45 µs per call of a small
Function, ~110 µs of a solver call with its six bound vectors, whatever the Function computes;
the same call through ``Function.buffer()`` costs 0.3–3 µs more than the evaluation itself).
:class:`BufferedFunction` owns one float array per input and output, bound to the Function's
buffer once; a call copies the arguments into them, evaluates, and returns copies of the
results. The owner of the Function keeps the BufferedFunction (one buffer per owner, not
shared between threads).

Not for generated code (``casadi.external``): its C keeps one work memory per function
(``CASADI_MAX_NUM_THREADS`` = 1), which a buffer holds for its lifetime, so every other call
of the same function — another buffer's, or a plain call — would get none and crash; for it,
:func:`call_once` and :func:`call_named_once` evaluate through a buffer made for one call.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from phasewalk.exceptions import ProblemError

__all__ = ["BufferedFunction", "call_named_once", "call_once", "evaluate_once"]


class BufferedFunction:
    """A Function with preallocated input and output buffers (module docstring).

    Inputs and outputs are dense (column-major, as ``numpy.ravel(order="F")``); an input not
    given in a call keeps the Function's default (``Function.default_in``).

    Args:
        function: The Function (symbolic or ``casadi.external``).

    Raises:
        ValueError: If an input or output is not dense, or ``function`` is generated code
            (module docstring).
    """

    __slots__ = ("_buf", "_eval", "_index", "_shapes", "defaults", "function", "inputs",
                 "outputs")

    def __init__(self, function: ca.Function) -> None:
        if function.class_name() == "External":
            raise ValueError(f"{function.name()}: generated code keeps one work memory per "
                             "function; a buffer would hold it (call it as usual)")
        self.function = function
        for kind, n, sparsity in (("input", function.n_in(), function.sparsity_in),
                                  ("output", function.n_out(), function.sparsity_out)):
            for i in range(n):
                if not sparsity(i).is_dense():
                    raise ValueError(f"{function.name()}: {kind} {i} is not dense")
        self.inputs = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self.outputs = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self.defaults = [float(function.default_in(i)) for i in range(function.n_in())]
        self._index = {name: i for i, name in enumerate(function.name_in())}
        self._shapes = [(function.name_out(i), function.size_out(i))
                        for i in range(function.n_out())]
        self._buf, self._eval = function.buffer()
        for i, a in enumerate(self.inputs):
            self._buf.set_arg(i, memoryview(a))
        for i, a in enumerate(self.outputs):
            self._buf.set_res(i, memoryview(a))

    def __call__(self, *args: Any, **named: Any) -> list[np.ndarray]:
        """Evaluate with positional and/or named inputs (the others at their defaults).

        Returns:
            Copies of the outputs, flat (column-major).
        """
        given = [False] * len(self.inputs)
        for i, a in enumerate(args):
            self._set(i, a)
            given[i] = True
        for name, a in named.items():
            i = self._index[name]
            self._set(i, a)
            given[i] = True
        for i, done in enumerate(given):
            if not done:
                self.inputs[i].fill(self.defaults[i])
        self._eval()
        return [o.copy() for o in self.outputs]

    def by_name(self, *args: Any, **named: Any) -> dict[str, np.ndarray]:
        """As a call, the outputs by name."""
        return dict(zip(self.function.name_out(), self(*args, **named), strict=True))

    def shaped(self, *args: Any, **named: Any) -> dict[str, np.ndarray]:
        """As a call, the outputs by name in their own shapes (size1 × size2)."""
        return {name: o.reshape(shape, order="F")
                for (name, shape), o in zip(self._shapes, self(*args, **named), strict=True)}

    def _set(self, i: int, value: Any) -> None:
        a = self.inputs[i]
        if isinstance(value, ca.DM):
            value = value.full()
        v = np.asarray(value, dtype=float)
        a[:] = v.ravel(order="F") if v.ndim > 1 else v


def call_once(fn: Any, x: np.ndarray) -> np.ndarray:
    """``fn``'s output (flat) for its input vector ``x``. A Function of one dense input and
    output, generated code included, is evaluated through a buffer made for this call alone:
    its one work memory is held only during the evaluation, as in a plain call, without
    converting the arguments to and from DM (~90 µs per call of a re-plan chain's ~470 inputs
    and ~330 outputs); the same values as the plain call, which every other callable gets.

    Raises:
        RuntimeError: The generated evaluation failed (as the plain call).
    """
    if not isinstance(fn, ca.Function) or fn.n_in() != 1 or fn.n_out() != 1 \
            or fn.nnz_in(0) != x.size or fn.numel_in(0) != x.size \
            or fn.nnz_out(0) != fn.numel_out(0) or fn.size2_out(0) != 1:
        return np.asarray(fn(x)).ravel()
    arg = np.ascontiguousarray(x, dtype=float)
    res = np.empty(fn.nnz_out(0))
    evaluate_once(fn, [arg], [res])
    return res


def call_named_once(fn: ca.Function, named: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``fn``'s outputs by name (flat arrays) for its inputs by name (flat arrays; an input
    not named keeps ``fn``'s default), through a buffer made for this call alone (as
    :func:`call_once`: generated code's one work memory is held only during the evaluation),
    without converting the arguments to and from DM (the re-plan NLP's generated solver: eight
    inputs and six outputs). The same values as the plain call.

    Raises:
        ProblemError: A name in ``named`` is not an input of ``fn`` (the plain call refuses it
            too; ignored, a misspelt warm start would silently start cold).
        ValueError: An input or output of ``fn`` is not dense, or an array has the wrong size.
        RuntimeError: The evaluation failed (as the plain call).
    """
    unknown = sorted(set(named) - set(fn.name_in()))
    if unknown:
        raise ProblemError(f"{fn.name()} inputs", unknown,
                           f"must be among {', '.join(fn.name_in())}")
    args = []
    for i, name in enumerate(fn.name_in()):
        if not fn.sparsity_in(i).is_dense():
            raise ValueError(f"{fn.name()}: input {name} is not dense")
        given = named.get(name)
        a = np.full(fn.nnz_in(i), float(fn.default_in(i))) if given is None else \
            np.array(given, dtype=float).ravel(order="F")
        if a.size != fn.nnz_in(i):
            raise ValueError(f"{fn.name()}: input {name} has {a.size} entries, needs "
                             f"{fn.nnz_in(i)}")
        args.append(a)
    res = []
    for i, name in enumerate(fn.name_out()):
        if not fn.sparsity_out(i).is_dense():
            raise ValueError(f"{fn.name()}: output {name} is not dense")
        res.append(np.empty(fn.nnz_out(i)))
    evaluate_once(fn, args, res)
    return dict(zip(fn.name_out(), res, strict=True))


def evaluate_once(fn: ca.Function, args: list[np.ndarray], res: list[np.ndarray]) -> None:
    """Evaluate ``fn`` once through a buffer made for this call, reading ``args`` and writing
    ``res`` in place (contiguous float arrays of each input's and output's nonzeros); the
    buffer and its work memory are released before returning.

    Raises:
        RuntimeError: The evaluation failed (as the plain call).
    """
    buf, evaluate = fn.buffer()
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for i, a in enumerate(res):
        buf.set_res(i, memoryview(a))
    evaluate()
    ret = buf.ret()
    del buf, evaluate  # release the work memory now
    if ret != 0:
        raise RuntimeError(f"Error in Function::call for '{fn.name()}': evaluation failed "
                           f"(return {ret})")
