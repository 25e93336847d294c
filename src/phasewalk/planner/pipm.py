r"""Prismatic Inverted Pendulum Model (PIPM) of Section 3.1 as CasADi Functions.

During step k the CoM p = (x, y, z) moves on the plane S_CoM,k of Eq. 3,

    z = a_k x + b_k y + c_k,

above the stance foot p_foot = (x_foot, y_foot, z_foot). With r = p − p_foot and the
inertial-plus-gravity force F = m (p̈ + g e_z), Eq. 2 reads r × F = −τ_CoM. Its components
along the surface's tangent vectors (1, 0, a) and (0, 1, b), with z̈ = a ẍ + b ÿ, give

    ẍ = ω² (x − x_foot) − ω²/(m g) (τ_y + b τ_z),
    ÿ = ω² (y − y_foot) + ω²/(m g) (τ_x + a τ_z),
    z̈ = a ẍ + b ÿ,

with ω² = g / z_apex (Eq. 5). The sagittal row is Eq. 4 as printed. **The lateral torque term
of the printed Eq. 4 carries a minus sign; Eq. 2 gives a plus sign, and this module follows
Eq. 2** (the tests integrate Eq. 2 itself to check it). The component of Eq. 2 along the surface
normal is not imposed: a prismatic leg cannot balance it, and it vanishes for zero torques, where
F is parallel to r and Eq. 2 holds in full.

With piecewise-constant torques each axis is a linear saddle about a shifted foot, so the flow
is closed form (the sagittal/lateral equivalence the paper notes after Algorithm 1):

    x(t) = x_e + (x_0 − x_e) cosh ωt + ẋ_0/ω sinh ωt,   x_e = x_foot + (τ_y + b τ_z)/(m g),
    y(t) = y_e + (y_0 − y_e) cosh ωt + ẏ_0/ω sinh ωt,   y_e = y_foot − (τ_x + a τ_z)/(m g).

The orbital energy E = ½ ẋ² − ½ ω² (x − x_e)² is conserved along it, so the phase-space curve
of a step through its apex (x_e, ẋ_apex) is ẋ² = ẋ_apex² + ω² (x − x_e)². The same Functions
serve the lateral axis with y in place of x.

Module cache: each Function here is a symbolic constant of its hashable arguments (none, or m
and g), built once and immutable; the plan enters as its inputs.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import casadi as ca
import numpy as np

from phasewalk.exceptions import PlanningError

__all__ = [
    "apex_height",
    "effective_foot",
    "omega",
    "omega_from_surface",
    "orbital_energy",
    "phase_curve",
    "pipm_flow",
    "surface_height",
    "travel_time",
]


@functools.cache
def apex_height() -> ca.Function:
    r"""z_apex of Eq. 5: height of the surface above the foot, z_apex = a x_f + b y_f + c − z_f.

    Returns:
        Function ``apex_height``: inputs ``surface`` (a, b, c) and ``foot`` (x, y, z) [m];
        output ``z_apex`` [m].
    """
    s = ca.SX.sym("surface", 3)
    f = ca.SX.sym("foot", 3)
    z = s[0] * f[0] + s[1] * f[1] + s[2] - f[2]
    return ca.Function("apex_height", [s, f], [z], ["surface", "foot"], ["z_apex"])


@functools.cache
def omega() -> ca.Function:
    r"""ω_k = sqrt(g / z_apex,k) (Eq. 5).

    Returns:
        Function ``omega``: inputs ``surface``, ``foot`` [m], ``g`` [m/s²]; output ``omega``
        [1/s] (NaN when the surface is not above the foot; see :func:`omega_from_surface`).
    """
    s = ca.SX.sym("surface", 3)
    f = ca.SX.sym("foot", 3)
    g = ca.SX.sym("g")
    w = ca.sqrt(g / apex_height()(s, f))
    return ca.Function("omega", [s, f, g], [w], ["surface", "foot", "g"], ["omega"])


def omega_from_surface(surface: Sequence[float], foot: Sequence[float], gravity: float,
                       step: int | None = None) -> float:
    r"""Numeric ω_k of Eq. 5, checking that the surface lies above the foot.

    Args:
        surface: (a_k, b_k, c_k) of Eq. 3.
        foot: Stance-foot position p_foot,k [m].
        gravity: g [m/s²].
        step: Step index k for the error message.

    Raises:
        PlanningError: If z_apex,k ≤ 0.
    """
    z = float(apex_height()(ca.DM(surface), ca.DM(foot)))
    if not z > 0.0:
        where = f"step {step}: " if step is not None else ""
        surf = ", ".join(f"{float(v):.4g}" for v in surface)
        ft = ", ".join(f"{float(v):.4g}" for v in foot)
        raise PlanningError(f"{where}CoM surface (a, b, c) = ({surf}) is not above the foot "
                            f"({ft}) m: z_apex = {z:.4g} m, must be > 0")
    return float(np.sqrt(gravity / z))


@functools.cache
def surface_height() -> ca.Function:
    r"""The CoM height on the surface of Eq. 3, z = a x + b y + c.

    Returns:
        Function ``surface_height``: inputs ``surface``, ``x`` [m], ``y`` [m]; output ``z`` [m].
    """
    s = ca.SX.sym("surface", 3)
    x = ca.SX.sym("x")
    y = ca.SX.sym("y")
    return ca.Function("surface_height", [s, x, y], [s[0] * x + s[1] * y + s[2]],
                       ["surface", "x", "y"], ["z"])


@functools.cache
def effective_foot(mass: float, gravity: float) -> ca.Function:
    r"""The point about which the torque-driven flow of Eq. 4 is a pure saddle.

    x_e = x_foot + (τ_y + b τ_z)/(m g), y_e = y_foot − (τ_x + a τ_z)/(m g) (signs of Eq. 2).

    Args:
        mass: m [kg].
        gravity: g [m/s²].

    Returns:
        Function ``effective_foot``: inputs ``foot`` [m], ``surface``, ``tau`` (τ_x, τ_y, τ_z)
        [N·m]; output ``foot_eff`` (x_e, y_e, z_foot) [m].
    """
    f = ca.SX.sym("foot", 3)
    s = ca.SX.sym("surface", 3)
    tau = ca.SX.sym("tau", 3)
    mg = mass * gravity
    fe = ca.vertcat(f[0] + (tau[1] + s[1] * tau[2]) / mg,
                    f[1] - (tau[0] + s[0] * tau[2]) / mg, f[2])
    return ca.Function("effective_foot", [f, s, tau], [fe], ["foot", "surface", "tau"],
                       ["foot_eff"])


@functools.cache
def pipm_flow(mass: float, gravity: float) -> ca.Function:
    r"""Closed-form PIPM flow of Eq. 4 (torque signs of Eq. 2) for one step.

    The initial state is x_r = (p, ṗ) (Section 3.1); its z and ż entries are not used: z follows
    the surface, z = a x + b y + c, ż = a ẋ + b ẏ, z̈ = a ẍ + b ÿ.

    Args:
        mass: m [kg].
        gravity: g [m/s²].

    Returns:
        Function ``pipm_flow``: inputs ``x0`` (x, y, z, ẋ, ẏ, ż) [m, m/s], ``t`` elapsed time
        [s], ``omega`` ω_k [1/s], ``foot`` p_foot,k [m], ``surface`` (a, b, c), ``tau``
        (τ_x, τ_y, τ_z) [N·m]; outputs ``p`` [m], ``v`` [m/s], ``a`` [m/s²] (3-vectors).
    """
    x0 = ca.SX.sym("x0", 6)
    t = ca.SX.sym("t")
    w = ca.SX.sym("omega")
    f = ca.SX.sym("foot", 3)
    s = ca.SX.sym("surface", 3)
    tau = ca.SX.sym("tau", 3)
    fe = effective_foot(mass, gravity)(f, s, tau)
    ch, sh = ca.cosh(w * t), ca.sinh(w * t)
    pos, vel, acc = [], [], []
    for i in (0, 1):
        d0 = x0[i] - fe[i]
        d = d0 * ch + x0[3 + i] / w * sh
        pos.append(fe[i] + d)
        vel.append(d0 * w * sh + x0[3 + i] * ch)
        acc.append(w**2 * d)
    a, b, c = s[0], s[1], s[2]
    p = ca.vertcat(pos[0], pos[1], a * pos[0] + b * pos[1] + c)
    v = ca.vertcat(vel[0], vel[1], a * vel[0] + b * vel[1])
    acc_v = ca.vertcat(acc[0], acc[1], a * acc[0] + b * acc[1])
    return ca.Function("pipm_flow", [x0, t, w, f, s, tau], [p, v, acc_v],
                       ["x0", "t", "omega", "foot", "surface", "tau"], ["p", "v", "a"])


@functools.cache
def orbital_energy() -> ca.Function:
    r"""Orbital energy E = ½ ẋ² − ½ ω² (x − x_foot)², conserved by the torque-free flow.

    With torques, pass the effective foot of :func:`effective_foot`; for the lateral axis pass
    (y, ẏ, y_foot).

    Returns:
        Function ``orbital_energy``: inputs ``x`` [m], ``xd`` [m/s], ``omega`` [1/s],
        ``x_foot`` [m]; output ``E`` [m²/s²].
    """
    x, xd, w, xf = (ca.SX.sym(n) for n in ("x", "xd", "omega", "x_foot"))
    e = 0.5 * xd**2 - 0.5 * w**2 * (x - xf) ** 2
    return ca.Function("orbital_energy", [x, xd, w, xf], [e], ["x", "xd", "omega", "x_foot"],
                       ["E"])


@functools.cache
def phase_curve() -> ca.Function:
    r"""The phase-space curve of a step through its apex: ẋ = sqrt(ẋ_apex² + ω² (x − x_foot)²).

    Returns:
        Function ``phase_curve``: inputs ``x`` [m], ``omega`` [1/s], ``x_foot`` [m],
        ``apex_velocity`` ẋ_apex [m/s]; output ``xd`` [m/s] (the forward branch, ẋ > 0).
    """
    x, w, xf, v = (ca.SX.sym(n) for n in ("x", "omega", "x_foot", "apex_velocity"))
    xd = ca.sqrt(v**2 + w**2 * (x - xf) ** 2)
    return ca.Function("phase_curve", [x, w, xf, v], [xd],
                       ["x", "omega", "x_foot", "apex_velocity"], ["xd"])


@functools.cache
def travel_time() -> ca.Function:
    r"""Time for the torque-free flow to carry the CoM from x_0 to x_1 (forward motion).

    The unstable coordinate u = (x − x_foot) + ẋ/ω grows as u(t) = u_0 e^{ωt}, so

        t = (1/ω) ln(u_1 / u_0),   ẋ_1 = sqrt(ẋ_0² + ω² ((x_1 − x_f)² − (x_0 − x_f)²)).

    Valid while ẋ > 0 on [x_0, x_1] (u_0 > 0); NaN otherwise.

    Returns:
        Function ``travel_time``: inputs ``x0`` [m], ``xd0`` [m/s], ``x1`` [m], ``omega``
        [1/s], ``x_foot`` [m]; output ``t`` [s].
    """
    x0, xd0, x1, w, xf = (ca.SX.sym(n) for n in ("x0", "xd0", "x1", "omega", "x_foot"))
    d0, d1 = x0 - xf, x1 - xf
    xd1 = ca.sqrt(xd0**2 + w**2 * (d1**2 - d0**2))
    t = ca.log((d1 + xd1 / w) / (d0 + xd0 / w)) / w
    return ca.Function("travel_time", [x0, xd0, x1, w, xf], [t],
                       ["x0", "xd0", "x1", "omega", "x_foot"], ["t"])
