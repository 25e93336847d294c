r"""Bézier polynomials in a normalized phase s ∈ [0, 1], for any casadi type or numpy.

A degree-n curve with control points P_0..P_n (columns of a d×(n+1) matrix) is

    B(s) = Σ_i b_{n,i}(s) P_i,   b_{n,i}(s) = C(n, i) s^i (1 − s)^{n−i},

with dB/ds = n Σ_i b_{n−1,i}(s) (P_{i+1} − P_i). Over a time interval [t_0, t_0 + T] the phase
is s = (t − t_0)/T, so d/dt = (1/T) d/ds. The curve is C^∞ in t, lies in the convex hull of its
control points (used for the clearance constraint through :func:`subdivision_matrix`), starts
at P_0 with velocity n (P_1 − P_0)/T and ends at P_n with velocity n (P_n − P_{n−1})/T.

Module cache (``_basis``): the Bernstein basis of degree n, a symbolic constant of n.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["bernstein", "bezier", "bezier_derivatives", "subdivision_matrix"]

_CASADI = (ca.SX, ca.MX, ca.DM)


def bernstein(n: int, s: Any) -> list[Any]:
    """The n+1 Bernstein polynomials b_{n,i}(s), i = 0..n (s scalar: float, SX, MX or DM)."""
    return [math.comb(n, i) * s**i * (1 - s) ** (n - i) for i in range(n + 1)]


def bezier(control: Any, s: Any) -> Any:
    """B(s) for control points as columns of a d×(n+1) matrix (casadi or numpy) [units of P].

    One matrix product with the basis vector (numpy's ``@``, or one casadi product).
    """
    n = control.shape[1] - 1
    if isinstance(control, np.ndarray) and not isinstance(s, _CASADI):
        return control @ np.asarray(bernstein(n, s), dtype=float)
    ctrl = ca.DM(control) if isinstance(control, np.ndarray) else control
    basis = _basis(n)(s) if isinstance(s, _CASADI) else ca.vertcat(*bernstein(n, s))
    return ca.mtimes(ctrl, basis)


@functools.cache
def _basis(n: int) -> ca.Function:
    """The Bernstein basis of degree n as one Function (s) → (n+1): called on a symbolic phase
    it expands in C++ instead of one Python-level casadi operation per term."""
    s = ca.SX.sym("s")
    return ca.Function(f"bernstein_{n}", [s], [ca.vertcat(*bernstein(n, s))])


def _differences(control: Any) -> Any:
    n = control.shape[1] - 1
    return n * (control[:, 1:] - control[:, :-1])


def bezier_derivatives(control: Any, s: Any, duration: Any) -> tuple[Any, Any, Any]:
    """B, dB/dt and d²B/dt² at phase s over a time interval of length ``duration`` T [s].

    Returns:
        Position [units of P], velocity [units/s] and acceleration [units/s²].
    """
    first = _differences(control)
    second = _differences(first)
    return (bezier(control, s), bezier(first, s) / duration,
            bezier(second, s) / duration**2)


def subdivision_matrix(n: int, s_a: float, s_b: float) -> np.ndarray:
    r"""Matrix S with Q = P Sᵀ the control points of B restricted to [s_a, s_b].

    The restricted curve u ↦ B(s_a + u (s_b − s_a)), u ∈ [0, 1], is again a degree-n Bézier; by
    the convex-hull property min_i Q_i ≤ B(s) ≤ max_i Q_i on [s_a, s_b], so linear bounds on Q
    bound the curve on the whole sub-interval, not only at samples.
    """
    u = np.linspace(0.0, 1.0, n + 1)
    on_u = np.array([bernstein(n, float(x)) for x in u])
    on_s = np.array([bernstein(n, float(s_a + x * (s_b - s_a))) for x in u])
    return np.linalg.solve(on_u, on_s)

