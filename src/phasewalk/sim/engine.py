r"""The physics-engine interface of the simulation loop, and phasewalk's own engine on Pinocchio.

The control loop (:mod:`phasewalk.sim.simulator`) does not know which engine runs under it. An
engine holds the state (t, q, v) of phasewalk's 12 coordinates and which foot is the stance
foot, and offers:

- :meth:`Engine.reset` — start from (t, q, v) with a stance foot at its foothold;
- :meth:`Engine.advance` — integrate under held inputs (τ, τ_ankle) to a time, stopping early at
  the swing foot's first contact with the ground (a touchdown event);
- :meth:`Engine.land` — after a touchdown: the impact (if the engine models it as a map) and
  the stance swap;
- :meth:`Engine.ground_wrench` — the ground's force on the stance foot and its moment about the
  stance ankle point, world frame;
- :meth:`Engine.set_velocity` — an impulsive velocity change (pushes);
- :meth:`Engine.failure` — engine-specific failures (a real foot tipping or slipping).

A third engine is a new module implementing these, not a new loop.

:class:`PinocchioEngine` is the paper's ideal foot: the stance ankle a rigid point contact held
by a constraint (:class:`~phasewalk.sim.dynamics.StanceDynamics`, RK4), the touchdown located to
``touchdown_tolerance`` on the ankle-height guard, and the rigid impact map Δ_f of Eq. 11.
:func:`make_engine` builds the engine a problem names (``physics.engine``).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import casadi as ca
import numpy as np

from phasewalk.model.biped import Biped
from phasewalk.planner.keyframes import Plan
from phasewalk.problem import EngineKind, Problem, Stance
from phasewalk.sim.dynamics import StanceDynamics
from phasewalk.sim.events import apply_impact, locate_touchdown

__all__ = ["GUARD_ARM", "Engine", "Landing", "PinocchioEngine", "make_engine"]

_LOG = logging.getLogger(__name__)

GUARD_ARM = 1e-3
"""Swing-ankle height above the landing terrain that arms the guard after lift-off [m]."""


@dataclass(frozen=True, slots=True)
class Landing:
    """What :meth:`Engine.land` reports.

    Attributes:
        v_minus: Velocity just before the touchdown (12).
        v_plus: Velocity after the impact (12); equal to ``v_minus`` for an engine whose
            contact resolves the impact over time.
        impulse: Ground impulse on the landing foot [N·s] (3) (0 for such an engine).
        ankle: World position of the landing ankle at the touchdown [m] (3).
    """

    v_minus: np.ndarray
    v_plus: np.ndarray
    impulse: np.ndarray
    ankle: np.ndarray


class Engine(Protocol):
    """What the simulation loop needs from a physics engine (module docstring)."""

    name: str
    t: float
    q: np.ndarray
    v: np.ndarray
    stance: Stance
    anchor: np.ndarray
    """Where the stance ankle was put down (world) [m] (3)."""
    rigid_contact: bool
    """True when the stance contact is an ideal constraint: the loop then checks the ground
    wrench against the sole's limits itself (a real foot tips or slips by itself instead)."""

    def reset(self, t: float, q: np.ndarray, v: np.ndarray, stance: Stance,
              anchor: np.ndarray) -> None:
        """Start at time t [s] from (q, v) with ``stance`` on the ground at ``anchor`` [m]."""
        ...

    def advance(self, tau: np.ndarray, tau_ankle: np.ndarray, until: float,
                landing_height: float) -> bool:
        """Integrate under held (τ [6], τ_ankle [3]) to ``until`` [s]; True if the swing foot
        touched down first (the state is then at the touchdown)."""
        ...

    def land(self) -> Landing:
        """Apply the touchdown: impact and stance swap (the landing foot becomes the stance)."""
        ...

    def ground_wrench(self, tau: np.ndarray, tau_ankle: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(force [N], moment about the stance ankle [N·m]) of the ground on the stance foot,
        world frame, under the inputs about to be applied."""
        ...

    def set_velocity(self, v: np.ndarray) -> None:
        """Replace v (an impulsive change, e.g. a push)."""
        ...

    def ankle(self, side: Stance) -> tuple[np.ndarray, np.ndarray]:
        """World position [m] and velocity [m/s] of one ankle point."""
        ...

    def failure(self) -> str:
        """An engine-specific failure now ('' if none)."""
        ...


class PinocchioEngine:
    """The ideal-foot engine (module docstring).

    Args:
        biped: The robot.
        sim_step: RK4 step [s].
        touchdown_tolerance: Bound on the located touchdown time error [s].
        steps: RK4 step Functions per stance (:func:`~phasewalk.sim.dynamics.build_rk4_step`,
            e.g. generated); None for Pinocchio's numeric algorithms.
    """

    name = "pinocchio"
    rigid_contact = True

    def __init__(self, biped: Biped, sim_step: float, touchdown_tolerance: float,
                 steps: Mapping[Stance, ca.Function] | None = None) -> None:
        self.biped = biped
        self.dyn = StanceDynamics(biped, steps=steps)
        self.h = sim_step
        self.tolerance = touchdown_tolerance
        self.t = 0.0
        self.q = np.zeros(12)
        self.v = np.zeros(12)
        self.stance = Stance.LEFT
        self.armed = False
        self._first: tuple | None = None
        """With step Functions: the first sub-step :meth:`ground_wrench` computed, with the
        state and inputs it is for (:meth:`advance` starts from it instead of recomputing)."""

    def reset(self, t: float, q: np.ndarray, v: np.ndarray, stance: Stance,
              anchor: np.ndarray) -> None:
        """See :meth:`Engine.reset`."""
        self.t, self.q, self.v = t, np.array(q, float), np.array(v, float)
        self.stance = stance
        self.armed = False
        self.dyn.set_stance(stance, anchor)

    def advance(self, tau: np.ndarray, tau_ankle: np.ndarray, until: float,
                landing_height: float) -> bool:
        """RK4 sub-steps to ``until``; the guard of Section 5.1 located to the tolerance."""
        first, self._first = self._first, None
        while self.t < until - 1e-12:
            dt = min(self.h, until - self.t)
            if (first is not None and dt == self.h and first[0] is self.q and first[1] is self.v
                    and first[2] == np.asarray(tau, float).tobytes()
                    and first[3] == np.asarray(tau_ankle, float).tobytes()):
                out = first[4]
                q1, v1, pos, vel = out["q1"], out["v1"], out["swing_pos"], out["swing_vel"]
            else:
                q1, v1, pos, vel = self.dyn.step_with_guard(self.q, self.v, tau, tau_ankle, dt)
            first = None
            height = pos[2] - landing_height
            if self.armed and height <= 0.0 and vel[2] < 0.0:
                s, q1, v1 = locate_touchdown(self.dyn, self.q, self.v, tau, tau_ankle, dt,
                                             landing_height, self.tolerance)
                self.t += s
                self.q, self.v = q1, v1
                return True
            self.armed = self.armed or height > GUARD_ARM
            self.t += dt
            self.q, self.v = q1, v1
        return False

    def land(self) -> Landing:
        """The rigid impact Δ_f at the landing ankle, then the stance swap."""
        landing = self.stance.other
        v_minus = self.v.copy()
        v_plus, impulse = apply_impact(self.biped, landing, self.q, self.v)
        ankle, _ = self.dyn.ankle(landing, self.q, self.v)
        self.v = np.array(v_plus)
        self.stance = landing
        self.armed = False
        self.dyn.set_stance(landing, ankle)
        return Landing(v_minus, self.v.copy(), np.asarray(impulse), ankle)

    def ground_wrench(self, tau: np.ndarray, tau_ankle: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The constraint force of the stance dynamics and τ_ankle itself (the ideal foot
        passes the ankle torque to the ground unchanged). With step Functions the force comes
        from the first RK4 sub-step, kept for :meth:`advance`."""
        if self.dyn.steps is not None:
            out = self.dyn.step_all(self.q, self.v, tau, tau_ankle, self.h)
            self._first = (self.q, self.v, np.asarray(tau, float).tobytes(),
                           np.asarray(tau_ankle, float).tobytes(), out)
            return out["force"], np.array(tau_ankle, float)
        _, force = self.dyn(self.q, self.v, tau, tau_ankle)
        return force, np.array(tau_ankle, float)

    def set_velocity(self, v: np.ndarray) -> None:
        """See :meth:`Engine.set_velocity`."""
        self.v = np.array(v, float)

    def ankle(self, side: Stance) -> tuple[np.ndarray, np.ndarray]:
        """See :meth:`Engine.ankle`."""
        return self.dyn.ankle(side, self.q, self.v)

    def failure(self) -> str:
        """The ideal foot neither tips nor slips: the loop checks its wrench instead."""
        return ""

    @property
    def anchor(self) -> np.ndarray:
        """Where the stance ankle is held [m] (3)."""
        return self.dyn.anchor


def make_engine(problem: Problem, biped: Biped, plan: Plan,
                generated_steps: bool | None = False) -> Engine:
    """The engine ``problem.physics.engine`` names, for the terrain of ``plan``'s footholds.

    The MuJoCo terrain is built once from these footholds (a later re-plan moves footholds,
    not the ground).

    Args:
        problem: Engine, step and contact settings.
        biped: The robot.
        plan: The plan whose footholds are the terrain.
        generated_steps: The Pinocchio engine's RK4 sub-steps: False (default) Pinocchio's
            numeric algorithms from Python; True the generated sub-step
            (:func:`~phasewalk.sim.dynamics.generated_rk4_steps`, one native call each; a
            failed compile raises); None the generated one where a C compiler exists and
            compiling succeeds, else (logged) the numeric one. Ignored by MuJoCo.

    Raises:
        CodegenError: If ``generated_steps`` is True and the steps cannot be compiled.
    """
    if problem.physics.engine is EngineKind.MUJOCO:
        from phasewalk.sim.mjcf import MjcfOptions
        from phasewalk.sim.mujoco_engine import MujocoEngine

        footholds = np.array([s.foot for s in plan.steps] + [plan.next_foot], dtype=float)
        options = MjcfOptions(problem.simulation.sim_step, problem.control.friction,
                              problem.physics.contact_time_constant,
                              problem.physics.elliptic_cone)
        return MujocoEngine(biped, footholds, options)
    steps = None if generated_steps is False else _steps(biped, generated_steps is True)
    return PinocchioEngine(biped, problem.simulation.sim_step,
                           problem.simulation.touchdown_tolerance, steps=steps)


def _steps(biped: Biped, required: bool) -> Any:
    """The generated RK4 sub-steps, or None (logged) without a compiler unless ``required``."""
    from phasewalk.codegen import compiled_or_fallback
    from phasewalk.sim.dynamics import generated_rk4_steps

    return compiled_or_fallback(lambda: generated_rk4_steps(biped), required=required,
                                what="the generated RK4 steps",
                                fallback="the Pinocchio engine runs Pinocchio's RK4 from Python",
                                log=_LOG)
