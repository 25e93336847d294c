r"""The phase-space robust hybrid automaton H_PSP of Def. 1 (Eq. 6, Appendix A) as data.

H_PSP = (Q, X, Σ, W, U, I, D, R, B, E, G, T) for a :class:`~phasewalk.planner.Plan`:

* Q = {q_l, q_r}: the stance foot (:class:`~phasewalk.problem.Stance`). A walk visits the
  modes in the order of its steps k = 1..N; the *location* of the automaton is (k, q_k).
* X: the continuous state x = (x, y, z, ẋ, ẏ, ż) of the CoM [m, m/s]; Σ: the PIPM flow of
  Eq. 4 on step k's surface about its foot (:func:`~phasewalk.planner.pipm_flow`); W, U: the
  torso-torque disturbance and input, |τ| ≤ τ_max.
* I: the plan's start (ζ_0, q_1, x(ζ_0)).
* D(q_k) = {x_sw,k−1 ≤ x < x_sw,k, ẋ > 0}: phase progression x lies between the step's
  guards (the first domain is open to the left, the last to the right).
* G(q_k, q_k+1) = {x ≥ x_sw,k}: the sagittal switch position of step k (the intersection of
  consecutive phase-space curves, Algorithm 1). The landing instant ζ_k is when it is hit.
* Reset: (x, y, ẋ, ẏ) are continuous; z, ż are projected onto the next surface,
  z⁺ = a x + b y + c, ż⁺ = a ẋ + b ẏ (Section 3).
* T(q_k, q_k+1): the jump termination set, the post-reset state of step k+1 at its start; on
  the nominal plan it is the single point :attr:`Edge.post_state`.
* B_q, R_q: the bundles of :mod:`phasewalk.planner.bundles` around step k's curve:
  B(ε) = {|σ_x| ≤ ε} and R = {|σ_x| ≤ ρ(x)} (Eqs. B1–B2), and the lateral B_y, R_y evaluated
  over the time left to ζ_k.

Classification of a measured state is one call of the cached ``casadi.Function``
:func:`classifier`, whose per-step data is a numeric table built once per plan, so it is cheap
enough for every control tick.

Module cache (``classifier``): a symbolic template per plan length N, a pure function of N,
immutable once built; the per-plan data is the table on the automaton.
"""

from __future__ import annotations

import enum
import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from phasewalk.planner.bundles import lateral_bundles, sagittal_bundles
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import Robustness, Stance

__all__ = ["Automaton", "Classification", "Domain", "Edge", "Region", "classifier"]

# Columns of the per-step table of :func:`classifier`.
_COLS = ("x_foot", "y_foot", "omega", "apex_velocity", "x_switch", "t_end", "lateral_energy",
         "side")


class Region(enum.Enum):
    """Where a CoM state lies relative to the robust bundles of its step (Defs. 2–3)."""

    INVARIANT = 0
    """Inside B(ε): the recovery law keeps it there."""
    RECOVERABLE = 1
    """Outside B(ε) but inside R: the torso torque returns it to B(ε) within ζ̄."""
    OUTSIDE = 2
    """Outside R: re-planning is triggered (Section 4.2)."""


@dataclass(frozen=True, slots=True)
class Domain:
    """D(q_k): the step's range of phase progression.

    Attributes:
        step: Step index k.
        mode: The stance q_k.
        x_min: Guard of the previous step, x_sw,k−1 (−inf for the first step) [m].
        x_max: Guard of this step, x_sw,k [m].
    """

    step: int
    mode: Stance
    x_min: float
    x_max: float

    def contains(self, state: Sequence[float]) -> bool:
        """Whether x_sw,k−1 ≤ x < x_sw,k and ẋ > 0."""
        return self.x_min <= state[0] < self.x_max and state[3] > 0


@dataclass(frozen=True, slots=True)
class Edge:
    """E(q_k, q_k+1) with its guard, reset and nominal jump termination point.

    Attributes:
        source: Step k.
        target: Step k+1 (N+1 for the final landing).
        source_mode: q_k.
        target_mode: q_k+1.
        guard_x: Switch position x_sw,k of G(q_k, q_k+1) [m].
        landing_instant: Nominal ζ_k [s].
        next_surface: Surface (a, b, c) of the target step (the reset projects onto it).
        post_state: Nominal post-reset state, the point of T(q_k, q_k+1) [m, m/s].
    """

    source: int
    target: int
    source_mode: Stance
    target_mode: Stance
    guard_x: float
    landing_instant: float
    next_surface: tuple[float, float, float]
    post_state: tuple[float, ...]

    def guard(self, state: Sequence[float]) -> bool:
        """Whether the state is in G(q_k, q_k+1): x ≥ x_sw,k."""
        return state[0] >= self.guard_x

    def reset(self, state: Sequence[float]) -> np.ndarray:
        r"""The reset: z⁺ = a x + b y + c, ż⁺ = a ẋ + b ẏ, the rest continuous."""
        x, y, _, xd, yd, _ = (float(v) for v in state)
        a, b, c = self.next_surface
        return np.array([x, y, a * x + b * y + c, xd, yd, a * xd + b * yd])


@dataclass(frozen=True, slots=True)
class Classification:
    """Location and bundle membership of one measured CoM state.

    Attributes:
        step: Step index k of the domain holding the state.
        mode: Its stance q_k.
        region: The worse of the sagittal and lateral regions.
        sagittal: Region of (x, ẋ) for B(ε), R(B(ε), ρ).
        lateral: Region of (y, ẏ) for B_y(ε), R_y.
        sigma: Sagittal deviation σ_x [m²/s²].
        rho: Recoverability width ρ(x) [m²/s²].
        sigma_lateral: Lateral deviation σ_y [m²/s²].
        finished: Whether the state is past the plan's last guard (x ≥ x_sw,N).
    """

    step: int
    mode: Stance
    region: Region
    sagittal: Region
    lateral: Region
    sigma: float
    rho: float
    sigma_lateral: float
    finished: bool


@functools.cache
def classifier(n_steps: int) -> ca.Function:
    r"""Location and bundle membership of a CoM state for a plan of ``n_steps`` steps.

    The step is the number of guards x_sw,j (j < N) with x ≥ x_sw,j, so the domains D(q_k)
    tile the phase axis; its row of ``table`` feeds :func:`~phasewalk.planner.bundles.
    sagittal_bundles` (Eqs. B1–B2) and :func:`~phasewalk.planner.bundles.lateral_bundles`
    with T = max(ζ_k − t, 0).

    Args:
        n_steps: N.

    Returns:
        Function ``classifier``: inputs ``t`` [s], ``state`` (x, y, z, ẋ, ẏ, ż), ``table``
        (N × 8: x_foot, y_foot, ω, ẋ_apex, x_switch, ζ_k, E_y*, side ±1), ``epsilon``
        [m²/s²], ``u_max`` ū = τ_max/(m g) [m], ``recovery_phase`` ζ̄ [m], ``w_max``
        w̄ = d_max/(m g) [m] (the bundles keep ū − w̄ against the disturbance); outputs
        ``position`` (k − k_1, 0-based), ``sigma``, ``rho``, ``sagittal`` and ``lateral``
        region codes (0 invariant, 1 recoverable, 2 outside), ``sigma_lateral``,
        ``finished``.
    """
    t = ca.SX.sym("t")
    s = ca.SX.sym("state", 6)
    table = ca.SX.sym("table", n_steps, len(_COLS))
    eps, um, zb = ca.SX.sym("epsilon"), ca.SX.sym("u_max"), ca.SX.sym("recovery_phase")
    wm = ca.SX.sym("w_max")
    x = s[0]
    pos = ca.SX(0)
    for j in range(n_steps - 1):
        pos += ca.if_else(x >= table[j, 4], 1, 0)
    row = [ca.SX(0)] * len(_COLS)
    for j in range(n_steps):
        sel = ca.if_else(pos == j, 1, 0)
        row = [row[c] + sel * table[j, c] for c in range(len(_COLS))]
    xf, yf, w, va, xs, t_end, ey, _ = row
    sig, in_b, rho, in_r, _, _ = sagittal_bundles()(x, s[3], xf, w, va, xs, eps, um, zb, wm)
    sig_y, in_by, _, in_ry = lateral_bundles()(s[1], s[4], yf, w, ey, ca.fmax(t_end - t, 0),
                                               eps, um, wm)
    code_x = ca.if_else(in_b, 0, ca.if_else(in_r, 1, 2))
    code_y = ca.if_else(in_by, 0, ca.if_else(in_ry, 1, 2))
    finished = x >= table[n_steps - 1, 4]
    return ca.Function("classifier", [t, s, table, eps, um, zb, wm],
                       [pos, sig, rho, code_x, code_y, sig_y, finished],
                       ["t", "state", "table", "epsilon", "u_max", "recovery_phase", "w_max"],
                       ["position", "sigma", "rho", "sagittal", "lateral", "sigma_lateral",
                        "finished"])


class _ClassifierBuffer:
    """:func:`classifier` evaluated in preallocated memory (it runs every control tick)."""

    __slots__ = ("_args", "_buf", "_call", "_out")

    def __init__(self, fn: ca.Function, table: np.ndarray, epsilon: float, u_max: float,
                 recovery_phase: float, w_max: float) -> None:
        # Dense casadi matrices are column-major: the transposed C array has that layout.
        self._args = [np.zeros(1), np.zeros(6), np.ascontiguousarray(table.T),
                      np.array([epsilon]), np.array([u_max]), np.array([recovery_phase]),
                      np.array([w_max])]
        self._out = np.zeros(fn.n_out())
        self._buf, self._call = fn.buffer()
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        for i in range(fn.n_out()):
            self._buf.set_res(i, memoryview(self._out[i:i + 1]))

    def __call__(self, t: float, state: Sequence[float]) -> list[float]:
        self._args[0][0] = t
        self._args[1][:] = state
        self._call()
        return self._out.tolist()


@dataclass(frozen=True, slots=True)
class Automaton:
    """H_PSP of Def. 1 for one plan: domains, guards, resets, edges, bundles.

    Build it with :meth:`from_plan`; a re-planned :class:`~phasewalk.planner.Plan` gets its
    own automaton the same way.

    Attributes:
        plan: The plan whose steps are the automaton's locations.
        modes: Q = (q_l, q_r).
        domains: D(q_k) per step.
        edges: E(q_k, q_k+1) per step; the last one is the final landing at ζ_N.
        epsilon: ε of B(ε) [m²/s²].
        u_max: ū = τ_max/(m g) [m].
        recovery_phase: ζ̄ [m].
        table: The per-step data of :func:`classifier` (N × 8).
        w_max: w̄ = d_max/(m g), the disturbance's equivalent shift [m].
    """

    plan: Plan
    modes: tuple[Stance, ...]
    domains: tuple[Domain, ...]
    edges: tuple[Edge, ...]
    epsilon: float
    u_max: float
    recovery_phase: float
    table: ca.DM = field(compare=False, repr=False)
    w_max: float = 0.0
    _buffer: _ClassifierBuffer | None = field(default=None, init=False, compare=False,
                                              repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_buffer", _ClassifierBuffer(
            classifier(len(self.domains)), np.array(self.table), self.epsilon, self.u_max,
            self.recovery_phase, self.w_max))

    @classmethod
    def from_plan(cls, plan: Plan, robustness: Robustness) -> Automaton:
        """The automaton of a plan with the bundle settings of a problem."""
        rows, domains, edges = [], [], []
        nxt = [(s.surface, s.start_state) for s in plan.steps[1:]]
        last = plan.steps[-1].switch_state
        a, b, c = plan.next_surface
        nxt.append((plan.next_surface, (last[0], last[1], a * last[0] + b * last[1] + c,
                                        last[3], last[4], a * last[3] + b * last[4])))
        x_prev = -np.inf
        for s, (surf, post) in zip(plan.steps, nxt, strict=True):
            y0, yd0 = s.start_state[1], s.start_state[4]
            ey = yd0**2 - s.omega**2 * (y0 - s.pivot[1]) ** 2
            xs = s.switch_state[0]
            rows.append([s.pivot[0], s.pivot[1], s.omega, s.apex_velocity, xs, s.t_end, ey,
                         1.0 if s.stance is Stance.LEFT else -1.0])
            domains.append(Domain(s.index, s.stance, x_prev, xs))
            edges.append(Edge(s.index, s.index + 1, s.stance, s.stance.other, xs, s.t_end,
                              tuple(surf), tuple(post)))
            x_prev = xs
        return cls(plan, (Stance.LEFT, Stance.RIGHT), tuple(domains), tuple(edges),
                   robustness.epsilon, robustness.tau_max / (plan.mass * plan.gravity),
                   robustness.recovery_phase, ca.DM(rows),
                   robustness.disturbance_max / (plan.mass * plan.gravity))

    def classify(self, t: float, state: Sequence[float]) -> Classification:
        """Location (k, q_k) and region of a measured CoM state at time t.

        Args:
            t: Time [s] (sets the lateral recovery horizon ζ_k − t).
            state: CoM (x, y, z, ẋ, ẏ, ż) [m, m/s].
        """
        pos, sig, rho, rx, ry, sig_y, done = self._buffer(t, state)
        d = self.domains[int(pos)]
        sag, lat = Region(int(rx)), Region(int(ry))
        return Classification(d.step, d.mode, Region(max(sag.value, lat.value)), sag, lat, sig,
                              rho, sig_y, bool(done))

    def needs_replan(self, t: float, state: Sequence[float]) -> bool:
        """Section 4.2's trigger: the state is outside the recoverability bundle R."""
        return self.classify(t, state).region is Region.OUTSIDE

    def position(self, step: int) -> int:
        """The 0-based position of step index k in the plan."""
        return step - self.domains[0].step

    def advance(self, step: int, state: Sequence[float]) -> tuple[int, np.ndarray]:
        """Fire every transition whose guard the state has reached, from location k.

        Args:
            step: Current step index k.
            state: CoM (x, y, z, ẋ, ẏ, ż) [m, m/s].

        Returns:
            The new step index (N+1 after the final landing) and the reset state.
        """
        s = np.asarray(state, float)
        while step <= self.domains[-1].step:
            edge = self.edges[self.position(step)]
            if not edge.guard(s):
                break
            s, step = edge.reset(s), edge.target
        return step, s
