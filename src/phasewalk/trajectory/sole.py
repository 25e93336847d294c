r"""Clearance of the level sole's box over the step ground, for Algorithm 2's ``sole_heights``.

The ground (``physics.ground = "steps"``) is one level patch per foothold, reaching halfway to
its neighbours, with a vertical riser there. The sole is level with its bottom face at the
ankle point, so with the ankle at x its box clears the ground if the ankle is above

    D(x) = max { z_i : patch i overlaps [x − R, x + R] },     R = L/2 + ``SOLE_REACH_MARGIN``,

(R growing, at each sample, by the ankle's travel to its neighbouring samples, so the box
clears the ground between samples too),

and the swing keeps it by c w(s) more (c = ``Trajectory.sole_clearance``, w the ramp of
``SOLE_RAMP``). The swing's x(s) depends on the touchdown velocity's x component only (the
heights move z alone), so :class:`SoleGround` gives the required heights h_j = D(x(s_j)) +
c w(s_j) for a touchdown velocity, and Algorithm 2's caller re-solves until the solution's own
h_j are those it was solved with (:func:`sole_heights_fixed_point`).

On level ground (every patch the swing passes at one height) there is nothing to add — the
ankle clearance is the sole's — and :meth:`SoleGround.of` returns None.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from phasewalk.trajectory.algorithm2 import SOLE_PHASES, SOLE_RAMP, SOLE_REACH_MARGIN
from phasewalk.trajectory.bezier import bezier
from phasewalk.trajectory.curves import swing_control_points

__all__ = ["MAX_PASSES", "SoleGround", "ground_patches", "sole_heights_fixed_point"]

MAX_PASSES = 4
"""Largest number of Algorithm 2 solves per step for the sole heights' fixed point."""

_RAMP = np.array([min(1.0, s / SOLE_RAMP, (1.0 - s) / SOLE_RAMP) for s in SOLE_PHASES])


@functools.cache
def _ankle_x_matrix() -> np.ndarray:
    """M (24×4) with x_Sw(s_j) = M (x_lift, T ẋ_lift, x_landing, T v_td,x) at ``SOLE_PHASES``:
    the swing curve's x is linear in those (its control points are), so M is read off the
    curve at unit inputs once, and the sole heights of a swing cost one small product (24
    curve evaluations cost ~0.5 ms, a casadi call from Python ~50 µs)."""
    lift, lift_v, land, v_td = (ca.SX.sym(n, 3) for n in ("lift", "lift_v", "landing", "v_td"))
    ctrl = swing_control_points(lift, lift_v, land, v_td, ca.SX.zeros(3), 1.0)
    x = ca.vertcat(*[bezier(ctrl, s)[0] for s in SOLE_PHASES])
    inputs = ca.vertcat(lift[0], lift_v[0], land[0], v_td[0])
    return np.array(ca.evalf(ca.jacobian(x, inputs)))


def ground_patches(ground: np.ndarray) -> np.ndarray:
    """The step ground of footholds (x, z) [m] (N×2) as patches (x_start, x_end, z) (N×3)."""
    g = np.asarray(ground, dtype=float)
    g = g[np.argsort(g[:, 0], kind="stable")]
    mids = 0.5 * (g[1:, 0] + g[:-1, 0])
    return np.column_stack([np.r_[-np.inf, mids], np.r_[mids, np.inf], g[:, 1]])


@dataclass(frozen=True, slots=True)
class SoleGround:
    """The ground and sole of one swing.

    Attributes:
        patches: Ground patches (x_start, x_end, z) [m] (N×3).
        reach: R = half the sole length plus ``SOLE_REACH_MARGIN`` [m].
        clearance: c [m].
        lift: Lift-off ankle position [m] (3).
        lift_velocity: Swing velocity at lift-off [m/s] (3).
        landing: Landing foothold [m] (3).
        duration: Swing duration T [s].
    """

    patches: np.ndarray
    reach: float
    clearance: float
    lift: np.ndarray
    lift_velocity: np.ndarray
    landing: np.ndarray
    duration: float

    @classmethod
    def of(cls, ground: np.ndarray, sole_length: float, clearance: float,
           lift: Sequence[float], lift_velocity: Sequence[float], landing: Sequence[float],
           duration: float) -> SoleGround | None:
        """The swing's sole ground, or None on level ground under the swing."""
        patches = ground_patches(ground)
        lo = min(float(lift[0]), float(landing[0])) - sole_length
        hi = max(float(lift[0]), float(landing[0])) + sole_length
        under = patches[(patches[:, 1] > lo) & (patches[:, 0] < hi), 2]
        if under.size == 0 or np.ptp(under) == 0.0:
            return None
        return cls(patches, sole_length / 2 + SOLE_REACH_MARGIN, clearance,
                   np.asarray(lift, float), np.asarray(lift_velocity, float),
                   np.asarray(landing, float), float(duration))

    def ankle_x(self, touchdown_velocity: np.ndarray) -> np.ndarray:
        """x_Sw(s_j) at ``SOLE_PHASES`` for a touchdown velocity [m]."""
        t = self.duration
        return _ankle_x_matrix() @ np.array([self.lift[0], t * self.lift_velocity[0],
                                             self.landing[0],
                                             t * float(touchdown_velocity[0])])

    def heights(self, touchdown_velocity: np.ndarray) -> np.ndarray:
        """h_j = D(x(s_j)) + c w(s_j) [m], one per ``SOLE_PHASES``; the dilation of sample j
        is R plus the ankle's travel to its farther neighbouring sample, so the sole clears
        the ground between samples too, and only as much as the swing moves there."""
        x = self.ankle_x(touchdown_velocity)
        step = np.abs(np.diff(x))
        travel = np.maximum(np.r_[step[0], step], np.r_[step, step[-1]])
        reach = self.reach + travel
        p = self.patches
        over = (p[None, :, 1] > (x - reach)[:, None]) & \
            (p[None, :, 0] < (x + reach)[:, None])
        d = np.where(over, p[None, :, 2], -np.inf).max(axis=1)
        return d + self.clearance * _RAMP


def sole_heights_fixed_point(sole: SoleGround, solve: Callable[[np.ndarray], np.ndarray],
                             first_guess: np.ndarray) -> tuple[np.ndarray, int]:
    """Re-solve until the required heights of the solution's own swing are those it was solved
    with.

    Args:
        sole: The swing's sole ground.
        solve: Solves Algorithm 2 for given heights h; returns its touchdown velocity.
        first_guess: Touchdown velocity for the first heights [m/s] (3).

    Returns:
        The heights of the last solve and the number of solves; after ``MAX_PASSES`` solves
        the last one's heights are returned even if its own differ (the 30 mm dilation covers
        the small x change of a last pass).
    """
    h = sole.heights(first_guess)
    for n in range(1, MAX_PASSES + 1):
        h_new = sole.heights(solve(h))
        if n == MAX_PASSES or np.array_equal(h_new, h):
            return h, n
        h = h_new
    return h, MAX_PASSES  # pragma: no cover - the loop returns
