"""Planning problems: validated, frozen dataclasses, read from and written to TOML.

A :class:`Problem` can be built in Python or loaded with :func:`load_problem`; the TOML file is
a serialization of the same objects (:func:`dump_problem` writes it back). Every field is checked
when its dataclass is constructed, so a bad value never reaches CasADi: the error names the
field, the value and what is allowed, e.g.
``steps[k=4].apex_velocity = -0.2: must be > 0 [m/s]``. Steps are counted from k = 1, as in
the plan table and the paper (``steps[k=4]`` is the fourth ``[[steps]]`` table); the entries of
a vector keep their 0-based index (``initial_error.position[2]`` is z).

Each field's bounds and unit live in its ``metadata`` (one table, one loop), not in ad-hoc
checks.
"""

from __future__ import annotations

import dataclasses
import difflib
import enum
import math
import os
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

from phasewalk.atomic import write_text_atomic
from phasewalk.exceptions import ProblemError

__all__ = [
    "Control",
    "ContactModel",
    "EngineKind",
    "Ground",
    "Physics",
    "HipReference",
    "InitialError",
    "Planner",
    "Problem",
    "Push",
    "Adoption",
    "LatencyModel",
    "ReplanStart",
    "ReplanTrigger",
    "ReplanStrategy",
    "Replanning",
    "Robot",
    "Robustness",
    "Simulation",
    "Stance",
    "Step",
    "Trajectory",
    "dump_problem",
    "load_problem",
    "problem_from_dict",
    "problem_to_dict",
]


class ContactModel(enum.Enum):
    """How the stance foot's contact limits are treated by the controller and simulator."""

    ASSUMED = "assumed"
    """Assumption 2: the foot stays flat and static; limits are only monitored."""
    ENFORCED = "enforced"
    """Friction, unilateral force and centre-of-pressure limits are QP constraints."""


class EngineKind(enum.Enum):
    """Which physics engine the simulation runs on."""

    PINOCCHIO = "pinocchio"
    """phasewalk's own: the ideal foot (a rigid point contact, rigid impacts), RK4."""
    MUJOCO = "mujoco"
    """MuJoCo: feet with mass on ankle hinges, box soles in soft contact with the terrain."""


class Ground(enum.Enum):
    """What the ground between footholds is (the terrain of the MuJoCo engine and of the
    sole-clearance constraint)."""

    STEPS = "steps"
    """Each foothold's height holds to halfway to its neighbours; a vertical riser there."""


class HipReference(enum.Enum):
    """How the trajectory generator turns the planned CoM p_CoM(t) into the hip output's
    reference p_H(t)."""

    COM_OFFSET = "com_offset"
    """p_H = p_CoM − δ, δ the robot's CoM relative to its hip in the nominal posture
    (:func:`phasewalk.model.posture.com_offset`): the plan is the whole-body CoM's."""
    COM = "com"
    """p_H = p_CoM: the paper's light-leg approximation (the hip is the CoM)."""


class Stance(enum.Enum):
    """The discrete modes of H_PSP (Def. 1): which foot is the stance foot."""

    LEFT = "left"
    RIGHT = "right"

    @property
    def other(self) -> Stance:
        """The opposite stance (the mode after a touchdown)."""
        return Stance.RIGHT if self is Stance.LEFT else Stance.LEFT


class ReplanStrategy(enum.Enum):
    """Re-planning strategies of Section 4.2."""

    NONE = "none"
    KEYFRAME = "keyframe"
    """Re-design the next keyframe: sagittal foot placement and apex velocity (Fig. 7)."""
    COM_SURFACE = "com_surface"
    """Re-design the next CoM surface, hence ω (Fig. 6); footholds kept, the apex velocity
    follows the new surface."""
    SWITCHING_INSTANT = "switching_instant"
    """Shift the contact switching instant (the next foot placement only)."""
    COMBINED = "combined"
    """Keyframes and CoM surfaces together."""
    AUTO = "auto"
    """The run-time supervisor chooses, at each disturbance, among keyframe (H = 1) and CoM
    surface (H = 1, 2) re-plans the one with the best predicted prospects on the full-order
    robot (``sim.supervisor.AUTO_CANDIDATES``), and adopts it only if predicted better than
    the plan in effect (whatever ``adoption`` says)."""


class LatencyModel(enum.Enum):
    """When a re-plan's references take effect in the simulated loop."""

    FIXED = "fixed"
    """``replanning.latency`` after the detection (0: at once, the computer of the paper)."""
    MEASURED = "measured"
    """After the wall time the re-plan took on this machine (detection → references)."""


class Adoption(enum.Enum):
    """Which computed re-plans the run-time supervisor adopts."""

    ALWAYS = "always"
    """Every successful re-plan (the paper's supervisor)."""
    PREDICTED = "predicted"
    """Only a re-plan predicted to do better on the full-order robot than the plan in effect
    (``sim.prospects``: joint, centre-of-pressure margins from the measured state)."""


class ReplanTrigger(enum.Enum):
    """Which detected disturbances the run-time supervisor re-plans for."""

    OUTSIDE_R = "outside_r"
    """Those whose measured state lies outside R (Section 4.2)."""
    DETECTION = "detection"
    """Every detected one (the adoption check decides whether the re-plan is taken)."""


class ReplanStart(enum.Enum):
    """The CoM state a re-plan starts from."""

    NOMINAL_JUMP = "nominal_jump"
    """The plan's CoM at the detection plus the detected velocity jump (Section 7.3's pushed
    state; the tracking error before the push stays the controller's)."""
    MEASURED = "measured"
    """The measured CoM state (p_H + δ, ṗ_H)."""


def _f(default: Any = dataclasses.MISSING, *, unit: str = "", doc: str = "", gt: float | None = None,
       ge: float | None = None, lt: float | None = None, le: float | None = None,
       length: int | None = None, min_length: int | None = None) -> Any:
    """A dataclass field with its unit, documentation and allowed range in ``metadata``."""
    meta = {"unit": unit, "doc": doc, "gt": gt, "ge": ge, "lt": lt, "le": le,
            "length": length, "min_length": min_length}
    if isinstance(default, (list, dict)):
        raise TypeError("mutable default")  # pragma: no cover - programming error
    return field(default=default, metadata=meta)


def _range_text(meta: dict[str, Any]) -> str:
    parts = []
    for key, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if meta.get(key) is not None:
            parts.append(f"{op} {meta[key]:g}")
    unit = f" [{meta['unit']}]" if meta.get("unit") else ""
    return ("must be " + " and ".join(parts) + unit) if parts else f"must be a finite number{unit}"


def _check_number(name: str, value: Any, meta: dict[str, Any], kind: type) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProblemError(name, value, f"must be a {'whole ' if kind is int else ''}number"
                           + (f" [{meta['unit']}]" if meta.get("unit") else ""))
    if kind is int and not isinstance(value, int):
        raise ProblemError(name, value, "must be a whole number")
    if not math.isfinite(value):
        raise ProblemError(name, value, "must be finite; " + _range_text(meta))
    ok = ((meta.get("gt") is None or value > meta["gt"])
          and (meta.get("ge") is None or value >= meta["ge"])
          and (meta.get("lt") is None or value < meta["lt"])
          and (meta.get("le") is None or value <= meta["le"]))
    if not ok:
        raise ProblemError(name, value, _range_text(meta))


def _validate(obj: Any) -> None:
    """Check every field of a dataclass instance against its type and metadata."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        hint = hints[f.name]
        meta = dict(f.metadata)
        origin = typing.get_origin(hint)
        args = typing.get_args(hint)
        optional = origin in (typing.Union, types.UnionType) and type(None) in args
        if optional:
            if value is None:
                continue
            hint = next(a for a in args if a is not type(None))
            origin, args = typing.get_origin(hint), typing.get_args(hint)
        if hint in (float, int):
            _check_number(f.name, value, meta, hint)
        elif hint is bool:
            if not isinstance(value, bool):
                raise ProblemError(f.name, value, "must be true or false")
        elif hint is str:
            if not isinstance(value, str):
                raise ProblemError(f.name, value, "must be a string")
        elif isinstance(hint, type) and issubclass(hint, enum.Enum):
            if not isinstance(value, hint):
                raise ProblemError(f.name, value,
                                   "must be one of " + ", ".join(repr(m.value) for m in hint))
        elif origin is tuple:
            if not isinstance(value, tuple):
                raise ProblemError(f.name, value, "must be a list")
            n = meta.get("length")
            if n is not None and len(value) != n:
                raise ProblemError(f.name, list(value), f"must have exactly {n} entries")
            if meta.get("min_length") is not None and len(value) < meta["min_length"]:
                raise ProblemError(f.name, list(value) if len(value) < 4 else f"{len(value)} entries",
                                   f"must have at least {meta['min_length']} entries")
            item = args[0]
            for i, v in enumerate(value):
                if item in (float, int):
                    try:
                        _check_number(f"{f.name}[{i}]", v, meta, item)
                    except ProblemError as e:
                        raise ProblemError(e.field, e.value, e.allowed) from None
                elif dataclasses.is_dataclass(item) and not isinstance(v, item):
                    raise ProblemError(f"{f.name}[k={i + 1}]", v,
                                       f"must be a {item.__name__} table")
        elif dataclasses.is_dataclass(hint):
            if not isinstance(value, hint):
                raise ProblemError(f.name, value, f"must be a [{f.name}] table")


# --------------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Step:
    """One walking step k: its keyframe and terrain (Algorithm 1 inputs (ii)-(iv)).

    Attributes:
        foot_x: Sagittal position of the stance foot x_foot,k [m].
        terrain_height: Terrain height at the foothold, z_foot,k [m].
        apex_velocity: Keyframe sagittal CoM apex velocity ẋ_apex,k [m/s].
        com_height: Desired CoM height above the foothold at the apex, z_apex,k [m]; it sets
            ω_k = sqrt(g / z_apex,k) (Eq. 5) when the planner constructs the CoM surfaces.
        surface: Optional explicit CoM surface (a_k, b_k, c_k) of Eq. 3,
            z = a_k x + b_k y + c_k [-, -, m]; when given it overrides ``com_height`` and the
            planner checks that it meets its neighbours at the switch positions.
    """

    foot_x: float = _f(unit="m", doc="sagittal stance-foot position", ge=-1e3, le=1e3)
    terrain_height: float = _f(0.0, unit="m", doc="terrain height at the foothold",
                               ge=-2.0, le=2.0)
    apex_velocity: float = _f(0.5, unit="m/s", doc="keyframe apex velocity", gt=0.0, le=5.0)
    com_height: float = _f(0.49, unit="m", doc="CoM height above the foothold at apex",
                           gt=0.0, le=3.0)
    surface: tuple[float, ...] | None = _f(None, doc="explicit CoM surface (a, b, c)",
                                           length=3, ge=-10.0, le=10.0)

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class Planner:
    """Reduced-order planner settings (Section 3).

    Attributes:
        step_width: Nominal lateral distance between consecutive footholds [m].
        initial_x: Sagittal CoM position at t = 0 [m]; must lie behind the first foothold
            within reach. The velocity there follows from step 1's keyframe.
        initial_y: Lateral CoM position at t = 0 [m] (the walking line).
        first_stance: Which foot is the stance foot of step 1: ``"left"`` or ``"right"``.
        gravity: Gravitational acceleration g [m/s²].
        mass: Whole-body mass m of the PIPM [kg]; it scales the torso-torque terms
            ω²/(m g)·τ of Eq. 4.
        optimize_keyframes: Whether the keyframe optimization chooses the CoM heights,
            surfaces and apex velocities so the legs reach every step and the ż jumps at the
            switches stay within ``zdot_jump_max`` (``planner.keyframe_optimization``);
            ``false`` takes the keyframes verbatim.
        com_height_min: Smallest apex CoM height above a foothold the optimization may
            choose [m].
        com_height_max: Largest apex CoM height above a foothold it may choose [m].
        apex_velocity_change: Largest change of a keyframe's apex velocity it may make [m/s].
        switch_fraction_min: Earliest switch position, as a fraction of the step from
            x_foot,k to x_foot,k+1 [-].
        switch_fraction_max: Latest switch position, as that fraction [-].
        reach_margin: Margin kept from the legs' reach (knee limits) at every switch pose,
            at the start and at mid-step [m].
        zdot_jump_max: Largest planned jump of ż at a switch (where the CoM surface changes
            slope) that the optimization leaves for the impact to meet [m/s]; Algorithm 2's
            (A2) residual ends up about this much (0.02 gives ≤ 0.026 m/s on every step of
            ``uneven_terrain``, 0.05 up to 0.056; with the swings shaped over the terrain
            (``trajectory.sole``) the ``enforced`` walk from small errors keeps its hip error
            under 1.2 cm after the second step at either).
        swing_headroom: Smallest height of the swing leg's hip joint, at mid-step, above the
            height the swing ankle must clear there (the highest of the three footholds plus
            ``trajectory.clearance``) [m]; with less, the swing knee folds and the swing foot
            swings out sideways until a hip roll joint limit stops it.
    """

    step_width: float = _f(0.2, unit="m", doc="nominal lateral foot separation", gt=0.0, le=1.0)
    initial_x: float = _f(-0.15, unit="m", doc="sagittal CoM position at t = 0")
    initial_y: float = _f(0.0, unit="m", doc="lateral CoM position at t = 0", ge=-1.0, le=1.0)
    first_stance: Stance = _f(Stance.LEFT, doc="stance foot of step 1: left or right")
    gravity: float = _f(9.81, unit="m/s^2", doc="gravitational acceleration", gt=0.0, le=30.0)
    mass: float = _f(38.0, unit="kg", doc="whole-body mass", gt=0.0, le=1e4)
    optimize_keyframes: bool = _f(True)
    com_height_min: float = _f(0.33, unit="m", doc="smallest apex CoM height chosen",
                               gt=0.0, le=3.0)
    com_height_max: float = _f(0.6, unit="m", doc="largest apex CoM height chosen",
                               gt=0.0, le=3.0)
    apex_velocity_change: float = _f(0.1, unit="m/s", doc="largest apex velocity change",
                                     ge=0.0, le=5.0)
    switch_fraction_min: float = _f(0.2, doc="earliest switch, fraction of the step",
                                    gt=0.0, lt=1.0)
    switch_fraction_max: float = _f(0.8, doc="latest switch, fraction of the step",
                                    gt=0.0, lt=1.0)
    reach_margin: float = _f(0.02, unit="m", doc="margin from the legs' reach", ge=0.0, le=0.2)
    zdot_jump_max: float = _f(0.02, unit="m/s", doc="largest planned ż jump at a switch",
                              ge=0.0, le=5.0)
    swing_headroom: float = _f(0.33, unit="m", doc="swing hip height above the clearance",
                               ge=0.0, le=2.0)

    def __post_init__(self) -> None:
        _validate(self)
        for lo, hi, unit in (("com_height_min", "com_height_max", "m"),
                             ("switch_fraction_min", "switch_fraction_max", "-")):
            if getattr(self, lo) >= getattr(self, hi):
                raise ProblemError(f"planner.{lo}", getattr(self, lo),
                                   f"must be < planner.{hi} = {getattr(self, hi):g} [{unit}]")


@dataclass(frozen=True, slots=True)
class Robustness:
    """Invariant and recoverability bundles (Section 4.1, Defs. 2-3).

    Attributes:
        epsilon: Half-width ε of the invariant bundle B(ε) in the orbital-energy deviation
            coordinate [m²/s²].
        tau_max: Torso-torque bound |τ| ≤ τ_max available for recovery [N·m].
        disturbance_max: Bound on the disturbance torque the invariant bundle must reject [N·m].
        recovery_phase: Phase increment ζ̄ within which a recoverable state returns to B(ε) [m].
    """

    epsilon: float = _f(0.02, unit="m^2/s^2", doc="invariant bundle half-width", gt=0.0)
    tau_max: float = _f(20.0, unit="N m", doc="torso torque bound", gt=0.0, le=1e4)
    disturbance_max: float = _f(2.0, unit="N m", doc="disturbance torque bound", ge=0.0)
    recovery_phase: float = _f(0.1, unit="m", doc="phase increment for recovery", gt=0.0)

    def __post_init__(self) -> None:
        _validate(self)
        if self.disturbance_max >= self.tau_max:
            raise ProblemError("disturbance_max", self.disturbance_max,
                               f"must be < tau_max = {self.tau_max:g} [N m]")


@dataclass(frozen=True, slots=True)
class Replanning:
    """Re-planning after disturbances (Section 4.2).

    Attributes:
        strategy: Which quantities the re-plan may change.
        horizon: Number of steps H the re-planning NLP spans (H = 1 is the paper's default).
        step_length_min: Smallest sagittal step length allowed [m].
        step_length_max: Largest sagittal step length allowed [m].
        step_width_min: Smallest lateral foot separation allowed [m].
        step_width_max: Largest lateral foot separation allowed [m].
        omega_min: Smallest ω allowed [1/s].
        omega_max: Largest ω allowed [1/s].
        apex_velocity_min: Smallest apex velocity allowed [m/s].
        apex_velocity_max: Largest apex velocity allowed [m/s].
        detection_threshold: Disturbance detector of the run-time loop: a change of the
            measured hip velocity between control ticks that departs from the previous
            change by more than this is an impulsive disturbance, after which the state is
            checked against R [m/s].
        swing_speed_max: Average swing-ankle speed the swing leg can sustain over the rest of
            a swing; a re-plan may move the next foothold and the landing instant only so far
            that the swing foot can still reach the foothold in the time left, at this
            speed or at the speed the nominal swing needs if that is more (``planner.replan``
            swing reach) [m/s].
        latency: Time from a disturbance's detection to the re-plan's references taking
            effect in the simulated loop under ``latency_model = "fixed"``; until then the
            references in effect run [s]. The default 10 ms covers the measured detection →
            references time of the current and next step (README, ``phasewalk bench``) with
            margin; 0 applies a re-plan at the instant of detection.
        latency_model: ``fixed`` (``latency``) or ``measured`` (the wall time each re-plan
            took in the run).
        adoption: ``predicted`` (adopt a re-plan only when its predicted prospects on the
            full-order robot beat the plan in effect's) or ``always``.
        start: The CoM state a re-plan starts from: ``nominal_jump`` or ``measured``.
        trigger: Re-plan for a detected disturbance whose state is ``outside_r`` (the paper),
            or at every ``detection`` (the adoption check then decides).
    """

    strategy: ReplanStrategy = _f(ReplanStrategy.KEYFRAME, doc="re-planning strategy")
    horizon: int = _f(1, doc="re-planning horizon in steps", ge=1, le=5)
    step_length_min: float = _f(0.1, unit="m", gt=0.0)
    step_length_max: float = _f(0.6, unit="m", gt=0.0)
    step_width_min: float = _f(0.05, unit="m", gt=0.0)
    step_width_max: float = _f(0.5, unit="m", gt=0.0)
    omega_min: float = _f(2.5, unit="1/s", gt=0.0)
    omega_max: float = _f(5.0, unit="1/s", gt=0.0)
    apex_velocity_min: float = _f(0.05, unit="m/s", gt=0.0)
    apex_velocity_max: float = _f(1.5, unit="m/s", gt=0.0)
    detection_threshold: float = _f(0.05, unit="m/s", gt=0.0, le=10.0)
    swing_speed_max: float = _f(3.0, unit="m/s", gt=0.0, le=20.0)
    latency: float = _f(0.01, unit="s", ge=0.0, le=1.0, doc="detection → references [s]")
    latency_model: LatencyModel = _f(LatencyModel.FIXED, doc="fixed or measured latency")
    adoption: Adoption = _f(Adoption.PREDICTED, doc="which re-plans are adopted")
    start: ReplanStart = _f(ReplanStart.NOMINAL_JUMP, doc="the re-plan's start state")
    trigger: ReplanTrigger = _f(ReplanTrigger.OUTSIDE_R, doc="which disturbances re-plan")

    def __post_init__(self) -> None:
        _validate(self)
        for lo, hi in (("step_length_min", "step_length_max"), ("step_width_min", "step_width_max"),
                       ("omega_min", "omega_max"), ("apex_velocity_min", "apex_velocity_max")):
            if getattr(self, lo) >= getattr(self, hi):
                raise ProblemError(lo, getattr(self, lo), f"must be < {hi} = {getattr(self, hi):g}")


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Middle-layer trajectory generator (Section 6, Algorithm 2).

    Attributes:
        clearance: Swing-ankle clearance over the terrain during the swing [m].
        min_touchdown_speed: Smallest downward swing-ankle speed at touchdown [m/s].
        max_swing_velocity: Box bound on each post-impact swing-ankle velocity component [m/s].
        max_trunk_rate: Box bound on each post-impact trunk angular rate [rad/s].
        max_touchdown_slope: Largest ratio of horizontal to downward swing-ankle speed at
            touchdown [-]: a swing foot that reaches the ground δz early or late lands about
            this ratio × δz from its foothold.
        upright_fraction: λ of condition (v): the trunk is upright after ζ_k + λ(ζ_{k+1} - ζ_k).
        hip_reference: ``com_offset`` (hip reference = planned CoM − the robot's CoM offset
            from the hip, so the plan is the whole-body CoM's) or ``com`` (hip = CoM, the
            paper's light-leg approximation).
        max_touchdown_speed: Largest downward swing-ankle speed at touchdown [m/s] (a real
            foot lands softly; with ``max_touchdown_slope`` it also bounds the horizontal).
        sole_clearance: How far above the terrain profile (the ground of
            ``physics.ground``) the level sole's box stays through the whole swing, its toe
            and heel corners included [m]; the margin ramps from 0 at lift-off and touchdown
            to this over the first and last 20 % of the swing.
        shaped_swings: Over uneven ground, choose each swing's shape (lift before advancing,
            lower after arriving, see ``trajectory.sole``) instead of the evenly spaced one
            alone.
    """

    clearance: float = _f(0.05, unit="m", ge=0.0, le=0.5)
    min_touchdown_speed: float = _f(0.05, unit="m/s", ge=0.0, le=5.0)
    max_swing_velocity: float = _f(3.0, unit="m/s", gt=0.0)
    max_trunk_rate: float = _f(5.0, unit="rad/s", gt=0.0)
    max_touchdown_slope: float = _f(2.0, gt=0.0)
    upright_fraction: float = _f(1.0 / 3.0, gt=0.0, lt=1.0)
    hip_reference: HipReference = _f(HipReference.COM_OFFSET)
    max_touchdown_speed: float = _f(1.0, unit="m/s", gt=0.0, le=5.0)
    sole_clearance: float = _f(0.01, unit="m", ge=0.0, le=0.2)
    shaped_swings: bool = _f(True)

    def __post_init__(self) -> None:
        _validate(self)
        if self.min_touchdown_speed > self.max_touchdown_speed:
            raise ProblemError("min_touchdown_speed", self.min_touchdown_speed,
                               f"must be <= max_touchdown_speed = {self.max_touchdown_speed:g} "
                               "[m/s]")
        if self.min_touchdown_speed > self.max_swing_velocity:
            raise ProblemError("min_touchdown_speed", self.min_touchdown_speed,
                               f"must be <= max_swing_velocity = {self.max_swing_velocity:g} "
                               "[m/s]")


@dataclass(frozen=True, slots=True)
class Control:
    """Low-level tracking controller (Section 5.2).

    Attributes:
        kp: Proportional gain K_P = kp·I [1/s²].
        kd: Derivative gain K_D = kd·I [1/s].
        contact_model: ``assumed`` (Assumption 2, limits monitored) or ``enforced``.
        friction: Coulomb friction coefficient μ of the stance foot [-].
        regularization: Weight of the QP's torque regularization [-].
        cop_margin: How far inside the sole's edges (sagittal, lateral) the ``enforced`` QP
            keeps the centre of pressure: it enforces a sole shrunk by twice this [m].
        yaw_margin: Fraction of the wrench cone's yaw-friction moment the ``enforced`` QP
            keeps in reserve [-].
        load_transfer_time: Load transfer at touchdown under ``enforced``: the new stance's
            sole polygon grows from 25 % to its full size over this time after first contact
            (0: the whole wrench at once) [s].
    """

    kp: float = _f(400.0, unit="1/s^2", gt=0.0, le=1e6)
    kd: float = _f(40.0, unit="1/s", gt=0.0, le=1e4)
    contact_model: ContactModel = _f(ContactModel.ASSUMED)
    friction: float = _f(0.8, gt=0.0, le=5.0)
    regularization: float = _f(1e-8, ge=0.0, le=1.0)
    cop_margin: tuple[float, ...] = _f((0.01, 0.005), unit="m", length=2, ge=0.0, le=0.5)
    yaw_margin: float = _f(0.1, ge=0.0, lt=1.0)
    load_transfer_time: float = _f(0.0, unit="s", ge=0.0, le=0.5)

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class InitialError:
    """Initial tracking error of the hip relative to the nominal CoM (Section 7).

    Attributes:
        position: p_H(0) − p_CoM(0) [m].
        velocity: ṗ_H(0) − ṗ_CoM(0) [m/s].
    """

    position: tuple[float, ...] = _f((0.0, 0.0, 0.0), unit="m", length=3, ge=-0.5, le=0.5)
    velocity: tuple[float, ...] = _f((0.0, 0.0, 0.0), unit="m/s", length=3, ge=-2.0, le=2.0)

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class Push:
    """An impulsive CoM velocity change (Section 7.3), given by position or by time.

    Attributes:
        delta_velocity: CoM velocity jump (ẋ, ẏ, ż) [m/s].
        at_x: Sagittal CoM position at which it is applied [m] (or ``at_time``).
        at_time: Time at which it is applied [s] (or ``at_x``).
    """

    delta_velocity: tuple[float, ...] = _f((0.2, 0.0, 0.0), unit="m/s", length=3,
                                            ge=-5.0, le=5.0)
    at_x: float | None = _f(None, unit="m")
    at_time: float | None = _f(None, unit="s", ge=0.0)

    def __post_init__(self) -> None:
        _validate(self)
        if (self.at_x is None) == (self.at_time is None):
            raise ProblemError("at_x", self.at_x, "give exactly one of at_x or at_time")


@dataclass(frozen=True, slots=True)
class Simulation:
    """Hybrid full-order simulator (Section 7).

    Attributes:
        sim_step: Fixed integration step [s].
        control_period: Zero-order-hold control period [s].
        replan: Whether re-planning runs in the loop.
        touchdown_tolerance: Bound on the located touchdown time error [s].
        max_step_overrun: How long past the nominal landing instant a touchdown may be late [s].
    """

    sim_step: float = _f(5e-4, unit="s", gt=0.0, le=0.01)
    control_period: float = _f(1e-3, unit="s", gt=0.0, le=0.05)
    replan: bool = _f(True)
    touchdown_tolerance: float = _f(1e-6, unit="s", gt=0.0, le=1e-2)
    max_step_overrun: float = _f(0.3, unit="s", gt=0.0)

    def __post_init__(self) -> None:
        _validate(self)
        ratio = self.control_period / self.sim_step
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ProblemError("control_period", self.control_period,
                               f"must be a whole multiple of sim_step = {self.sim_step:g} [s]")


@dataclass(frozen=True, slots=True)
class Physics:
    """The physics engine under the control loop and the ground it stands on.

    Attributes:
        engine: ``pinocchio`` (the ideal foot) or ``mujoco`` (real feet, soft contact).
        ground: What the ground between footholds is; ``steps``: each foothold's height holds
            to halfway to the next foothold, with a vertical riser there.
        contact_time_constant: Time constant of MuJoCo's soft sole contact (``solref``) [s].
        elliptic_cone: MuJoCo's friction cone: elliptic (true) or pyramidal (false).
    """

    engine: EngineKind = _f(EngineKind.PINOCCHIO)
    ground: Ground = _f(Ground.STEPS)
    contact_time_constant: float = _f(5e-3, unit="s", gt=0.0, le=0.1)
    elliptic_cone: bool = _f(True)

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class Robot:
    """The robot model.

    Attributes:
        urdf: Path of the URDF; relative paths are resolved against the problem file's folder.
            Empty means phasewalk's own 9-DoF biped (``models/biped.urdf``).
    """

    urdf: str = _f("", doc="URDF path; empty for the bundled biped")

    def __post_init__(self) -> None:
        _validate(self)


@dataclass(frozen=True, slots=True)
class Problem:
    """A whole planning-and-control problem.

    Attributes:
        name: Short name, used for output files.
        steps: The walking steps k = 1..N, in order.
        planner: Planner settings.
        robustness: Bundle settings.
        replanning: Re-planning settings.
        trajectory: Trajectory-generator settings.
        control: Controller settings.
        initial_error: Initial tracking error.
        push: Optional disturbance.
        simulation: Simulator settings.
        physics: Physics engine and ground.
        robot: Robot model.
        base_dir: Folder that relative paths refer to (the problem file's folder).
    """

    name: str = _f("problem")
    steps: tuple[Step, ...] = _f((), min_length=2)
    planner: Planner = _f(Planner())
    robustness: Robustness = _f(Robustness())
    replanning: Replanning = _f(Replanning())
    trajectory: Trajectory = _f(Trajectory())
    control: Control = _f(Control())
    initial_error: InitialError = _f(InitialError())
    push: Push | None = _f(None)
    simulation: Simulation = _f(Simulation())
    physics: Physics = _f(Physics())
    robot: Robot = _f(Robot())
    base_dir: str = _f(".")

    def __post_init__(self) -> None:
        _validate(self)
        for k in range(1, len(self.steps)):
            if self.steps[k].foot_x <= self.steps[k - 1].foot_x:
                raise ProblemError(f"steps[k={k + 1}].foot_x", self.steps[k].foot_x,
                                   f"must be > steps[k={k}].foot_x = "
                                   f"{self.steps[k - 1].foot_x:g} [m] (footholds increase)")
        if self.steps and self.planner.initial_x >= self.steps[0].foot_x:
            raise ProblemError("planner.initial_x", self.planner.initial_x,
                               f"must be < steps[k=1].foot_x = {self.steps[0].foot_x:g} [m]")

    @property
    def n_steps(self) -> int:
        """Number of walking steps N."""
        return len(self.steps)

    def urdf_path(self) -> Path | None:
        """The robot URDF's resolved path, or None for the bundled biped."""
        if not self.robot.urdf:
            return None
        p = Path(self.robot.urdf)
        return p if p.is_absolute() else Path(self.base_dir) / p

    def replace(self, **changes: Any) -> Problem:
        """A copy with some top-level fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------------------------
# TOML <-> dataclasses
# --------------------------------------------------------------------------------------------

_SKIP_IN_FILE = {"base_dir"}


def _convert(hint: Any, value: Any, name: str) -> Any:
    """Turn a TOML value into the type ``hint`` names (lists to tuples, tables to dataclasses)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = next(a for a in args if a is not type(None))
        return _convert(inner, value, name)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(value)
        except ValueError:
            raise ProblemError(name, value, "must be one of "
                               + ", ".join(repr(m.value) for m in hint)) from None
    if dataclasses.is_dataclass(hint):
        if not isinstance(value, dict):
            raise ProblemError(name, value, f"must be a table [{name}]")
        return _build(hint, value, name)
    if origin is tuple:
        if not isinstance(value, list):
            raise ProblemError(name, value, "must be a list")
        item = (lambda i: f"{name}[k={i + 1}]") if dataclasses.is_dataclass(args[0]) \
            else (lambda i: f"{name}[{i}]")  # steps count from 1; vector entries from 0
        return tuple(_convert(args[0], v, item(i)) for i, v in enumerate(value))
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.name not in _SKIP_IN_FILE]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        where = f"{prefix}.{key}" if prefix else key
        if key not in names:
            near = difflib.get_close_matches(key, names, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ProblemError(where, value, f"unknown key (allowed: {', '.join(names)}){hint}")
        kwargs[key] = _convert(hints[key], value, where)
    try:
        return cls(**kwargs)
    except ProblemError as e:
        raise e.prefixed(prefix) from None
    except TypeError as e:  # a required field is missing
        missing = [f.name for f in dataclasses.fields(cls)
                   if f.default is dataclasses.MISSING and f.name not in kwargs]
        if missing:
            where = f"{prefix}.{missing[0]}" if prefix else missing[0]
            raise ProblemError(where, None, "is required") from None
        raise ProblemError(prefix or "problem", data, str(e)) from None


def problem_from_dict(data: dict[str, Any], base_dir: str | os.PathLike[str] = ".") -> Problem:
    """Build a :class:`Problem` from a dict shaped like the TOML file.

    Args:
        data: The parsed TOML document.
        base_dir: Folder against which relative paths in the problem are resolved.

    Raises:
        ProblemError: Naming the first bad field.
    """
    if "steps" not in data:
        raise ProblemError("steps", None, "is required: at least 2 [[steps]] tables")
    problem = _build(Problem, data, "")
    return dataclasses.replace(problem, base_dir=str(base_dir))


def _check_urdf(problem: Problem) -> None:
    """The robot URDF named by a problem file must exist and have a <robot> root element."""
    path = problem.urdf_path()
    if path is None:
        return
    if not path.is_file():
        raise ProblemError("robot.urdf", problem.robot.urdf,
                           f"does not exist or is not a file (resolved to {path})")
    try:
        root = ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError, UnicodeDecodeError) as e:
        raise ProblemError("robot.urdf", problem.robot.urdf, f"is not a URDF ({e})") from None
    if root.tag != "robot":
        raise ProblemError("robot.urdf", problem.robot.urdf,
                           f"is not a URDF: root element <{root.tag}>, expected <robot>")


def load_problem(path: str | os.PathLike[str]) -> Problem:
    """Read a problem TOML file.

    Args:
        path: The file.

    Raises:
        ProblemError: If the file cannot be read, is not TOML, or holds a bad field.
    """
    p = Path(path)
    if not p.is_file():
        raise ProblemError("problem file", str(p), "does not exist or is not a file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ProblemError("problem file", str(p), f"is not valid TOML ({e})") from None
    problem = problem_from_dict(data, base_dir=p.resolve().parent)
    _check_urdf(problem)
    if problem.name == "problem" and "name" not in data:
        problem = dataclasses.replace(problem, name=p.stem)
    return problem


def problem_to_dict(problem: Problem) -> dict[str, Any]:
    """The TOML-shaped dict of a problem (inverse of :func:`problem_from_dict`)."""

    def conv(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: conv(getattr(v, f.name)) for f in dataclasses.fields(v)
                    if f.name not in _SKIP_IN_FILE and getattr(v, f.name) is not None}
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, tuple):
            return [conv(x) for x in v]
        return v

    return conv(problem)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")  # pragma: no cover


def _toml_text(d: dict[str, Any]) -> str:
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items()
             if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))]
    for k, v in d.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines += ["", f"[[{k}]]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def dump_problem(problem: Problem, path: str | os.PathLike[str]) -> None:
    """Write a problem as TOML, atomically (temporary file, then rename)."""
    write_text_atomic(path, _toml_text(problem_to_dict(problem)), "problem file")


def _type_name(hint: Any) -> str:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return _type_name(next(a for a in args if a is not type(None))) + " (optional)"
    if origin is tuple:
        return f"list of {_type_name(args[0])}"
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        return " \\| ".join(f'"{m.value}"' for m in hint)
    return getattr(hint, "__name__", str(hint))


def _attribute_docs(cls: type) -> dict[str, str]:
    """The ``Attributes:`` descriptions of a Google-style class docstring, one line each."""
    lines = (cls.__doc__ or "").split("Attributes:", 1)[-1].splitlines()
    docs: dict[str, str] = {}
    current = ""
    for line in lines:
        stripped = line.strip()
        if not stripped:
            continue
        head, sep, rest = stripped.partition(": ")
        if sep and head.isidentifier() and line.startswith(" " * 8) and \
                not line.startswith(" " * 12):
            current = head
            docs[current] = rest.strip()
        elif current:
            docs[current] += " " + stripped
    return docs


def reference_table() -> str:
    """The problem-file reference as Markdown: every key, its type, unit, default and range.

    The README embeds this table; a test keeps the two identical.
    """
    rows = ["| key | meaning | type | unit | default | allowed |", "|---|---|---|---|---|---|"]
    sections: list[tuple[str, type]] = [("", Problem)]
    hints_p = typing.get_type_hints(Problem)
    for f in dataclasses.fields(Problem):
        hint = hints_p[f.name]
        inner = next((a for a in typing.get_args(hint) if dataclasses.is_dataclass(a)), hint)
        if typing.get_origin(hint) is tuple and dataclasses.is_dataclass(inner):
            sections.append((f"[[{f.name}]]", inner))
        elif dataclasses.is_dataclass(inner):
            sections.append((f"[{f.name}]", inner))
    for prefix, cls in sections:
        hints = typing.get_type_hints(cls)
        docs = _attribute_docs(cls)
        for f in dataclasses.fields(cls):
            if f.name in _SKIP_IN_FILE:
                continue
            hint = hints[f.name]
            if prefix == "" and (dataclasses.is_dataclass(hint) or f.name in ("steps", "push")):
                continue
            meta = f.metadata
            if f.default is dataclasses.MISSING:
                default = "required"
            elif isinstance(f.default, enum.Enum):
                default = f'"{f.default.value}"'
            elif isinstance(f.default, tuple):
                default = "[" + ", ".join(f"{v:g}" for v in f.default) + "]" if f.default else "[]"
            elif f.default is None:
                default = "none"
            elif isinstance(f.default, float):
                default = f"{f.default:g}"
            elif isinstance(f.default, bool):
                default = "true" if f.default else "false"
            else:
                default = repr(f.default).replace("'", '"')
            allowed = _range_text(dict(meta)) if hint in (float, int) or (
                typing.get_origin(hint) is tuple and typing.get_args(hint)[0] in (float, int)
            ) else ""
            allowed = allowed.replace("must be ", "").replace("a finite number", "finite")
            allowed = allowed.split(" [")[0]
            if meta.get("length"):
                allowed = f"{meta['length']} entries" + (f", each {allowed}" if allowed else "")
            key = f"{prefix} {f.name}".strip()
            meaning = docs.get(f.name, "").split(" [")[0].replace("|", "\\|")
            rows.append(f"| `{key}` | {meaning} | {_type_name(hint)} | "
                        f"{meta.get('unit', '') or '-'} | {default} | {allowed or '-'} |")
    return "\n".join(rows)
