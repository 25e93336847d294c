"""Buffered Function calls (phasewalk/buffered.py) against the plain casadi call."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from phasewalk.buffered import BufferedFunction, call_named_once
from phasewalk.exceptions import ProblemError


def _function() -> ca.Function:
    a, b = ca.SX.sym("a", 2, 3), ca.SX.sym("b", 3)
    return ca.Function("f", [a, b], [a @ b + ca.sin(b[0]), ca.sumsqr(a) * b.T],
                       ["a", "b"], ["y", "z"], {"default_in": [0.0, 2.0]})


def test_buffered_call_equals_the_plain_call() -> None:
    """Positional, named and defaulted inputs give the plain call's outputs (column-major,
    1e-15); results are copies, not views of the buffers."""
    f, rng = _function(), np.random.default_rng(0)
    fb = BufferedFunction(f)
    for _ in range(5):
        a, b = rng.normal(size=(2, 3)), rng.normal(size=3)
        want = [np.asarray(o).ravel(order="F") for o in f(a, b)]
        for got in (fb(a, b), fb(b=b, a=a), list(fb.by_name(a, b=b).values())):
            for g, w in zip(got, want, strict=True):
                np.testing.assert_allclose(g, w, rtol=0, atol=1e-15)
    first = fb(a, b)[0]
    fb(2 * a, b)
    np.testing.assert_allclose(first, np.asarray(f(a, b)[0]).ravel(), atol=1e-15)
    default = [np.asarray(o).ravel(order="F") for o in f(a, np.full(3, 2.0))]
    for g, w in zip(fb(a), default, strict=True):  # b at its default 2
        np.testing.assert_allclose(g, w, atol=1e-15)


def test_buffered_call_refuses_wrong_sizes_and_sparse_functions() -> None:
    """A wrong-sized argument raises; a sparse input is refused at construction."""
    fb = BufferedFunction(_function())
    with pytest.raises(ValueError):
        fb(np.zeros((2, 3)), np.zeros(4))
    x = ca.SX.sym("x", ca.Sparsity.diag(3))
    with pytest.raises(ValueError, match="not dense"):
        BufferedFunction(ca.Function("g", [x], [ca.sum1(x)]))


def test_shaped_outputs_have_the_plain_call_names_and_shapes() -> None:
    """``shaped`` gives every output under its name in the plain call's shape and values."""
    f, rng = _function(), np.random.default_rng(1)
    fb = BufferedFunction(f)
    a, b = rng.normal(size=(2, 3)), rng.normal(size=3)
    want = f.call({"a": a, "b": b})
    got = fb.shaped(a, b=b)
    assert list(got) == ["y", "z"]
    for name, value in got.items():
        assert value.shape == want[name].shape
        np.testing.assert_array_equal(value, np.asarray(want[name]))


def test_a_one_call_buffer_by_name_equals_the_plain_call() -> None:
    """call_named_once: named and defaulted inputs give the plain call's outputs by name
    (bit for bit); a wrong-sized input raises ValueError naming it; a name that is no
    input of the Function is a ProblemError naming it and the inputs."""
    f, rng = _function(), np.random.default_rng(1)
    a, b = rng.normal(size=(2, 3)), rng.normal(size=3)
    got = call_named_once(f, {"a": a, "b": b})
    for name, want in f(a=a, b=b).items():
        assert np.array_equal(got[name], np.asarray(want).ravel(order="F"))
    default = call_named_once(f, {"a": a})  # b at its default 2
    assert np.array_equal(default["y"], np.asarray(f(a, np.full(3, 2.0))[0]).ravel())
    with pytest.raises(ValueError, match="input b has 2 entries, needs 3"):
        call_named_once(f, {"a": a, "b": b[:2]})
    with pytest.raises(ProblemError, match="'lam_x0'.*must be among a, b"):
        call_named_once(f, {"a": a, "lam_x0": b})  # a misspelt name is refused, not ignored
