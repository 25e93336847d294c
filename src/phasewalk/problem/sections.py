"""The sections of a problem file: one frozen, validated dataclass per TOML table.

The steps and the planner, robustness, re-planning, trajectory, control, initial-error, push,
simulation, physics and robot settings.
"""

from __future__ import annotations

from dataclasses import dataclass

from phasewalk.exceptions import ProblemError
from phasewalk.problem.choices import (
    Adoption,
    ContactModel,
    EngineKind,
    Ground,
    HipReference,
    LatencyModel,
    ReplanStart,
    ReplanStrategy,
    ReplanTrigger,
    Stance,
)
from phasewalk.problem.fields import _f, _validate

__all__ = [
    "Control",
    "InitialError",
    "Physics",
    "Planner",
    "Push",
    "Replanning",
    "Robot",
    "Robustness",
    "Simulation",
    "Step",
    "Trajectory",
]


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
