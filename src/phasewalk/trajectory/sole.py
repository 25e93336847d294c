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

Swing shape. The swing's inner control points sit horizontally at the fractions
``SWING_ADVANCE`` (evenly spaced) of the way from P_1 to P_5. Over a riser just ahead of the
lift-off foot that shape cannot be met: the toe, L/2 ahead of the ankle, reaches a riser 0.15 m
ahead (half the foothold spacing) at s ≈ 0.1, when a degree-6 curve leaving the ground with
zero vertical speed has risen by a few centimetres, not the riser's up to 0.3 m (measured: 30
of the ±0.15 m sweep's 100 terrains refused so, "sole clearance at s = 0.12 … = −0.068 m").
:func:`solve_over_ground` therefore tries the shapes of ``SWING_SHAPES`` in order: the even
one first (a step it solves keeps its swing), then P_2 above P_1 (the foot lifts before it
advances), P_4 above P_5 (it lowers once it has arrived: a heel over a drop's edge just before
touchdown) and ``LIFT_FIRST`` = (0, 1/2, 1), both. A shape whose swing leaves the joint limits
(the caller's check) counts as failed. The clearance rows themselves are unchanged: the toe
still clears the terrain.

Module cache (``_ankle_x_matrix``): a numeric constant of the swing shape ``advance`` (a tuple),
read-only for its callers.
"""

from __future__ import annotations

import functools
import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from phasewalk.exceptions import TrajectoryError, UnreachableError
from phasewalk.trajectory.algorithm2_nlp import SOLE_PHASES, SOLE_RAMP, SOLE_REACH_MARGIN
from phasewalk.trajectory.bezier_polynomials import bezier
from phasewalk.trajectory.curves import SWING_ADVANCE, swing_control_points

__all__ = ["LIFT_FIRST", "MAX_PASSES", "STEEP_SLOPE", "SWING_ACCELERATION_OK", "SWING_SHAPES", "SoleGround", "ground_patches",
           "peak_vertical_acceleration", "sole_heights_fixed_point", "solve_over_ground"]

LIFT_FIRST = (0.0, 0.5, 1.0)
"""Swing shape that lifts before it advances and lowers after it arrives (fractions of P_2,
P_3, P_4 between P_1 and P_5) [-]."""
STEEP_SLOPE = 0.5
"""Landing slope bound σ [-] of :func:`solve_over_ground`'s second start."""
SWING_ACCELERATION_OK = 60.0
"""[m/s²] A swing whose peak vertical acceleration (its control polygon's bound) is at most this
is kept without trying further shapes."""
SWING_SHAPES = (SWING_ADVANCE, (0.0, 0.5, 0.75), (0.25, 0.5, 1.0), LIFT_FIRST, (0.0, 0.0, 0.75),
                (0.25, 1.0, 1.0))
"""The swing shapes :func:`solve_over_ground` tries over uneven ground, in order: the even one,
one that only lifts first (a riser after lift-off), one that only lowers last (a drop's edge
before touchdown), and ``LIFT_FIRST`` (both)."""

MAX_PASSES = 4
"""Largest number of Algorithm 2 solves per step for the sole heights' fixed point."""

_RAMP = np.array([min(1.0, s / SOLE_RAMP, (1.0 - s) / SOLE_RAMP) for s in SOLE_PHASES])


@functools.cache
def _ankle_x_matrix(advance: tuple[float, ...] = SWING_ADVANCE) -> np.ndarray:
    """M (24×4) with x_Sw(s_j) = M (x_lift, T ẋ_lift, x_landing, T v_td,x) at ``SOLE_PHASES``:
    the swing curve's x is linear in those (its control points are), so M is read off the
    curve at unit inputs once per swing shape ``advance``, and the sole heights of a swing cost
    one small product (24 curve evaluations cost ~0.5 ms, a casadi call from Python ~50 µs)."""
    lift, lift_v, land, v_td = (ca.SX.sym(n, 3) for n in ("lift", "lift_v", "landing", "v_td"))
    ctrl = swing_control_points(lift, lift_v, land, v_td, ca.SX.zeros(3), 1.0, advance)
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
        advance: Horizontal fractions of the swing's P_2, P_3, P_4 between P_1 and P_5 [-].
        ankle_clearance: How far the ankle itself stays above the terrain under it inside
            ``window`` [m] (``Trajectory.clearance``).
        window: The phases (s_a, s_b) of the ankle's terrain-aware clearance (see
            :meth:`heights`); None for none.
    """

    patches: np.ndarray
    reach: float
    clearance: float
    lift: np.ndarray
    lift_velocity: np.ndarray
    landing: np.ndarray
    duration: float
    advance: tuple[float, float, float] = SWING_ADVANCE
    ankle_clearance: float = 0.0
    window: tuple[float, float] | None = None

    @classmethod
    def of(cls, ground: np.ndarray, sole_length: float, clearance: float,
           lift: Sequence[float], lift_velocity: Sequence[float], landing: Sequence[float],
           duration: float, ankle_clearance: float = 0.0,
           window: tuple[float, float] | None = None) -> SoleGround | None:
        """The swing's sole ground, or None on level ground under the swing;
        ``ankle_clearance`` and ``window`` as the attributes."""
        patches = ground_patches(ground)
        lo = min(float(lift[0]), float(landing[0])) - sole_length
        hi = max(float(lift[0]), float(landing[0])) + sole_length
        under = patches[(patches[:, 1] > lo) & (patches[:, 0] < hi), 2]
        if under.size == 0 or np.ptp(under) == 0.0:
            return None
        return cls(patches, sole_length / 2 + SOLE_REACH_MARGIN, clearance,
                   np.asarray(lift, float), np.asarray(lift_velocity, float),
                   np.asarray(landing, float), float(duration), SWING_ADVANCE,
                   float(ankle_clearance), None if window is None else
                   (float(window[0]), float(window[1])))

    def ankle_x(self, touchdown_velocity: np.ndarray) -> np.ndarray:
        """x_Sw(s_j) at ``SOLE_PHASES`` for a touchdown velocity [m]."""
        t = self.duration
        return _ankle_x_matrix(tuple(float(a) for a in self.advance)) @ np.array(
            [self.lift[0], t * self.lift_velocity[0], self.landing[0],
             t * float(touchdown_velocity[0])])

    def heights(self, touchdown_velocity: np.ndarray) -> np.ndarray:
        """h_j = D(x(s_j)) + c w(s_j) [m], one per ``SOLE_PHASES``; the dilation of sample j
        is R plus the ankle's travel to its farther neighbouring sample, so the sole clears
        the ground between samples too, and only as much as the swing moves there.

        Inside ``window`` (and at the first sample after it, so that its descending end is
        covered too) h_j is also at least A(x(s_j)) + ``ankle_clearance``, A the highest
        terrain under the ankle point itself on its way to the neighbouring samples (the
        dilation of D without the sole's R): the ankle clearance over the terrain actually
        under the ankle, which replaces the window's one height over the highest foothold
        on uneven ground (see :mod:`phasewalk.trajectory.clearance`). Between samples the
        rising ankle may be a few millimetres lower at the window's start (s_a = 0.25, the
        first sample inside 0.28; measured ≤ 5.5 mm on the rough terrains; the sample before,
        0.24, as a row made the ``sqpmethod`` solve of the uneven problem's first step stop
        1.5e-8 m/s from IPOPT's optimum). The sole's own rows hold there as everywhere."""
        x = self.ankle_x(touchdown_velocity)
        step = np.abs(np.diff(x))
        travel = np.maximum(np.r_[step[0], step], np.r_[step, step[-1]])
        h = self._highest(x, self.reach + travel) + self.clearance * _RAMP
        if self.window is None:
            return h
        s = np.asarray(SOLE_PHASES)
        gap = s[1] - s[0]
        inside = (s > self.window[0] - 1e-12) & (s < self.window[1] + gap + 1e-12)
        ankle = self._highest(x, travel) + self.ankle_clearance
        return np.where(inside, np.maximum(h, ankle), h)

    def _highest(self, x: np.ndarray, reach: np.ndarray) -> np.ndarray:
        """The highest patch overlapping [x_j − reach_j, x_j + reach_j] at each sample [m]."""
        p = self.patches
        over = (p[None, :, 1] > (x - reach)[:, None]) & \
            (p[None, :, 0] < (x + reach)[:, None])
        return np.where(over, p[None, :, 2], -np.inf).max(axis=1)


def sole_heights_fixed_point(sole: SoleGround, solve: Callable[[np.ndarray], np.ndarray],
                             first_guess: np.ndarray) -> tuple[np.ndarray, int]:
    """Re-solve until the required heights of the solution's own swing are those it was solved
    with.

    If that has not happened after ``MAX_PASSES`` solves (the heights are piecewise constant
    in x, so the iteration can cycle between two swings), up to ``MAX_PASSES`` more solves
    take the largest heights seen so far, h ← max(h, h(own)), until the solution keeps its
    own heights (h(own) ≤ h; the sequence only rises through the finitely many patch heights).
    A swing that still does not keep them is refused rather than kept (measured: rough terrain
    run 1's step 5 swing, kept after 4 passes, put its sole 0.11 m into a riser).

    Args:
        sole: The swing's sole ground.
        solve: Solves Algorithm 2 for given heights h; returns its touchdown velocity.
        first_guess: Touchdown velocity for the first heights [m/s] (3).

    Returns:
        The heights of the last solve, which its swing keeps, and the number of solves.

    Raises:
        TrajectoryError: The swing does not keep its own heights after 2 ``MAX_PASSES``
            solves (the caller tries another shape).
    """
    h = sole.heights(first_guess)
    for n in range(1, MAX_PASSES + 1):
        h_new = sole.heights(solve(h))
        if np.array_equal(h_new, h):
            return h, n
        if n < MAX_PASSES:
            h = h_new
    for n in range(MAX_PASSES + 1, 2 * MAX_PASSES + 1):
        if np.all(h_new <= h):
            return h, n - 1
        h = np.maximum(h, h_new)
        h_new = sole.heights(solve(h))
    if np.all(h_new <= h):
        return h, 2 * MAX_PASSES
    j = int(np.argmax(h_new - h))
    raise TrajectoryError("sole heights", "not converged",
                          f"sole clearance at s = {SOLE_PHASES[j]:.2f}: the swing needs "
                          f"{h_new[j]:.3f} m there after {2 * MAX_PASSES} solves, was solved "
                          f"for {h[j]:.3f} m")


def solve_over_ground(sole: SoleGround, solve: Callable[[np.ndarray], np.ndarray],
                      configure: Callable[[tuple[float, float, float], float], None],
                      slope: float, naive: np.ndarray,
                      check: Callable[[], tuple[float, Any]], restore: Callable[[Any], None],
                      search: bool = True,
                      shapes: tuple[tuple[float, float, float], ...] | None = None,
                      start: np.ndarray | None = None) -> tuple[float, float, float]:
    """Algorithm 2 over uneven ground: for each swing shape of ``SWING_SHAPES`` in turn, the
    sole heights' fixed point started from the touchdown velocity of the swing without the
    sole rows (a start an SQP can continue from), else from ``naive`` with the landing slope
    bound tightened to ``STEEP_SLOPE``. The first that solves is kept if its swing's peak
    vertical acceleration is at most ``SWING_ACCELERATION_OK``; else every shape is tried and
    the solved one with the smallest peak kept (an even swing that must stay above a drop's
    edge until late plunges at up to 160 m/s², saturating the hip and knee torques).

    The second start matters before a drop: the swing without the sole rows may land fast
    forward (measured 1.98 m/s), so its ankle is still behind the drop's edge late in the
    swing, and the heights of that swing ask the sole to stay above the higher patch until just
    before touchdown, which no swing meets; the NLP, which sees the heights as fixed, keeps
    choosing that fast touchdown. With the horizontal touchdown speed bounded by
    ``STEEP_SLOPE`` × the vertical (a stricter landing-slope row: the foot lands more steeply)
    the ankle arrives early and the fixed point converges.

    Args:
        sole: The swing's sole ground.
        solve: Solves Algorithm 2 for given heights h (−1000: no ground) with the shape and
            slope bound last configured; returns its touchdown velocity; raises
            ``TrajectoryError`` if it fails.
        configure: Sets the swing shape and the landing slope bound σ the next solves use.
        slope: The settings' σ (``Trajectory.max_touchdown_slope``) [-].
        naive: The second start's touchdown velocity [m/s] (3), e.g. straight down.
        check: Accepts the last solve, returning its swing's peak vertical acceleration
            [m/s²] and a snapshot of it, or raises ``UnreachableError`` (a pose along the
            swing out of the legs' reach or joint limits: a swing that lifts early may fold
            the hip past its limit), and the next candidate is tried.
        restore: Makes a snapshot's solve the last one again.
        search: False keeps the first shape that solves whatever its peak (a re-plan, whose
            latency matters more).
        shapes: The shapes to try; None for ``SWING_SHAPES``.
        start: A touchdown velocity to start the first shape's fixed point from instead of the
            swing without the sole rows (a re-plan's old solution: one solve fewer).

    Returns:
        The shape solved with.

    Raises:
        TrajectoryError: The even shape's failure if no shape solves (the shapes tried named).
    """
    first: TrajectoryError | UnreachableError | None = None
    best: tuple[float, tuple[float, float, float], Any] | None = None
    shapes = SWING_SHAPES if shapes is None else shapes
    for advance in shapes:
        shaped = dataclasses.replace(sole, advance=advance)
        for steep in (False, True):
            configure(advance, min(slope, STEEP_SLOPE) if steep else slope)
            try:
                if steep:
                    guess = np.asarray(naive, dtype=float)
                elif start is not None and advance == shapes[0]:
                    guess = np.asarray(start, dtype=float)
                else:
                    guess = solve(np.full(len(SOLE_PHASES), -1e3))
                sole_heights_fixed_point(shaped, solve, guess)
                peak, snapshot = check()
            except (TrajectoryError, UnreachableError) as e:
                first = e if first is None else first
                continue
            if not search or peak <= SWING_ACCELERATION_OK:
                return advance
            if best is None or peak < best[0]:
                best = (peak, advance, snapshot)
            break  # the steep start only for a shape that did not solve
    if best is not None:
        restore(best[2])
        return best[1]
    tried = (f" (swing shapes tried: {list(shapes)}, each also with the landing slope "
             f"σ ≤ {STEEP_SLOPE:g})")
    if isinstance(first, TrajectoryError):
        raise TrajectoryError(first.solver, first.status, first.detail + tried) from None
    raise UnreachableError(f"{first}{tried}") from None


def peak_vertical_acceleration(control: np.ndarray, duration: float) -> float:
    """Bound on |z̈| of a swing: the largest |second difference| of its control heights times
    n(n − 1)/T² (the curve's second derivative is a Bézier curve of those points) [m/s²].

    Args:
        control: The swing's 3×(n+1) control points [m].
        duration: T [s].
    """
    z = np.asarray(control, dtype=float)[2]
    n = z.size - 1
    return float(np.max(np.abs(np.diff(z, 2))) * n * (n - 1) / duration**2)
