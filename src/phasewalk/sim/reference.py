r"""What the simulator tracks, step by step, and the hook through which a supervisor re-targets it.

A reference is any ``casadi.Function`` ``outputs`` [t] → [p (9), dp (9), ddp (9)] giving the
nominal outputs of Eq. 20 for the stance of the step containing t (at exactly ζ_k: step k+1),
or any object with such an ``outputs`` attribute (e.g. ``trajectory.NominalTrajectory``),
paired with the :class:`~phasewalk.planner.Plan` whose steps give the windows [ζ_{k−1}, ζ_k).

Actual touchdowns T_k differ from ζ_k. The simulator therefore evaluates each step's
reference in its own window and extends it linearly outside: for t past ζ_k (late touchdown)
step k's outputs continue from ζ_k⁻ at their velocity there (p̈ = 0), so the swing foot keeps
descending at its nominal touchdown velocity; for t before ζ_{k−1} (early touchdown) step k's
outputs are extended backwards from ζ_{k−1} the same way.

The re-planning layer plugs in as a :class:`Supervisor`: called every control tick with the
current :class:`TickState`, it returns None (keep going) or a :class:`Retarget` with a new plan
and reference, which take effect at once (the current step keeps its index k).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from phasewalk.planner.keyframes import Plan, StepPlan
from phasewalk.problem import Stance
from phasewalk.trajectory import WINDOW_EDGE, NominalTrajectory, step_outputs

__all__ = ["EDGE", "Retarget", "StepReference", "Supervisor", "TickState", "outputs_function"]

EDGE = WINDOW_EDGE
"""How far inside ζ_k a step's window ends [s] (the Function switches steps at ζ_k)."""


def outputs_function(reference: Any) -> ca.Function:
    """The [t] → [p, dp, ddp] Function of a reference (a Function or an object holding one)."""
    fn = reference if isinstance(reference, ca.Function) else getattr(reference, "outputs", None)
    if not isinstance(fn, ca.Function) or fn.n_in() != 1 or fn.n_out() < 3:
        raise TypeError("reference must be a casadi.Function [t] -> [p, dp, ddp] or have one "
                        "as its 'outputs' attribute")
    return fn


class StepReference:
    """Per-step nominal outputs with the linear extension of the module docstring.

    A :class:`~phasewalk.trajectory.NominalTrajectory` is evaluated step by step through the
    one prebuilt :func:`~phasewalk.trajectory.step_outputs` Function and each record's
    parameters θ_k (no Function is built for a new reference: a re-plan is new numbers); any
    other reference through its own Function. Passing a StepReference shares its evaluator.

    Args:
        reference: See :func:`outputs_function`, a NominalTrajectory, or a StepReference.
        plan: The plan whose steps give the windows.
    """

    __slots__ = ("_buf", "_eval", "_out", "_t", "_th", "_theta", "com_offset", "plan")

    def __init__(self, reference: Any, plan: Plan) -> None:
        self.plan = plan
        if isinstance(reference, StepReference):
            self._buf, self._eval, self._out = reference._buf, reference._eval, reference._out
            self._t, self._th, self._theta = reference._t, reference._th, reference._theta
            self.com_offset = reference.com_offset
            return
        # δ of the hip references p_CoM − δ (NominalTrajectory.com_offset; zero for others)
        self.com_offset = np.asarray(getattr(reference, "com_offset", np.zeros(3)), float)
        self._t = np.zeros(1)
        self._out = (np.zeros(9), np.zeros(9), np.zeros(9))
        if isinstance(reference, NominalTrajectory):
            fn = step_outputs()
            self._theta: dict[int, np.ndarray] | None = {r.index: r.reference
                                                         for r in reference.steps}
            self._th = np.zeros(fn.size1_in(1))
        else:
            f = outputs_function(reference)
            t = ca.MX.sym("t")
            outs = f(t)
            fn = ca.Function("reference", [t], [ca.densify(ca.reshape(o, 9, 1))
                                                for o in outs[:3]], ["t"], ["p", "dp", "ddp"])
            self._theta, self._th = None, np.zeros(0)
        self._buf, self._eval = fn.buffer()
        self._buf.set_arg(0, memoryview(self._t))
        if self._theta is not None:
            self._buf.set_arg(1, memoryview(self._th))
        for i, arr in enumerate(self._out):
            self._buf.set_res(i, memoryview(arr))

    def raw(self, t: float, index: int | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference's own (p, ṗ, p̈) at t (copies): step ``index``'s curves (default:
        the plan's step at t) for a NominalTrajectory, else its Function at t.

        Raises:
            KeyError: If step ``index`` has no record.
        """
        if self._theta is not None:
            k = self.plan.step_at(t).index if index is None else index
            self._th[:] = self._theta[k]
        self._t[0] = t
        self._eval()
        return self._out[0].copy(), self._out[1].copy(), self._out[2].copy()

    def parameters(self, index: int) -> np.ndarray | None:
        """θ_k of step ``index`` for :func:`~phasewalk.trajectory.step_outputs` (a
        NominalTrajectory's record), or None (another reference, or no record yet)."""
        if self._theta is None:
            return None
        return self._theta.get(index)

    def has_step(self, index: int) -> bool:
        """Whether step ``index`` has references (a partially regenerated trajectory's later
        steps do not, until they are completed)."""
        return self._theta is None or index in self._theta

    def __call__(self, step: StepPlan, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p, ṗ, p̈) of ``step`` at t, extended linearly outside [t_start, t_end)."""
        lo, hi = step.t_start, step.t_end - EDGE
        if lo <= t <= hi:
            return self.raw(t, step.index)
        edge = hi if t > hi else lo
        p, dp, _ = self.raw(edge, step.index)
        return p + dp * (t - edge), dp, np.zeros(9)


@dataclass(frozen=True, slots=True)
class TickState:
    """What a supervisor sees at a control tick.

    Attributes:
        t: Time [s].
        q: Configuration (12) (a copy).
        v: Velocity (12) (a copy).
        step: Index k of the current step.
        stance: The stance foot.
    """

    t: float
    q: np.ndarray
    v: np.ndarray
    step: int
    stance: Stance


@dataclass(frozen=True, slots=True)
class Retarget:
    """New references from a supervisor.

    Attributes:
        plan: The new plan (its steps keep the original numbering k).
        reference: Its nominal outputs (see :func:`outputs_function`).
        text: One-line reason, logged with the REPLAN event.
        data: Numbers to log with it (e.g. the re-plan latency [s]).
    """

    plan: Plan
    reference: Any
    text: str = "re-planned"
    data: dict[str, float] | None = None


@runtime_checkable
class Supervisor(Protocol):
    """Called at every control tick, before the controller; may re-target the run."""

    def __call__(self, state: TickState) -> Retarget | None:
        """Return new references, or None to keep the current ones."""
        ...
