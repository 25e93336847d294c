r"""Invariant and recoverability bundles of the PIPM (Section 4.1, Defs. 2–3).

Dynamics with torso torque. From Eq. 2 on the surface z = a x + b y + c (with τ_z = 0), the
PIPM of one step is, with ω² = g / z_apex and a disturbance torque τ_d, |τ_d| ≤ d_max,

    ẍ = ω² (x − x_f) − ω² (τ_y + τ_d,y) / (m g),    ÿ = ω² (y − y_f) + ω² (τ_x + τ_d,x) / (m g).

(The lateral torque enters with a + sign when derived from Eq. 2; Eq. 4 as printed has −.)
Write ū = τ_max / (m g) [m] for the largest equivalent centre-of-pressure shift of the input,
w̄ = d_max / (m g) [m] for the disturbance's, and ū − w̄ for the authority the input keeps
against the worst disturbance (``robustness.disturbance_max``).

Deviation coordinate. The orbital energy E_x = ẋ² − ω² (x − x_f)² is constant along every
torque-free curve of the step; the nominal curve has E_x* = ẋ_apex². The deviation
σ_x = E_x − E_x* is therefore constant along the nominal phase-space curve and zero on it.
With torque,

    dE_x/dt = 2 ẋ (ẍ − ω² (x − x_f)) = −2 ω² ẋ (τ_y + τ_d,y) / (m g),

and, as long as ẋ > 0, in the phase progression variable x

    dσ_x/dx = −2 ω² (τ_y + τ_d,y) / (m g).                                    (B1)

σ_x is driven linearly in phase, independently of the state: over a phase increment Δx the
largest decrease of |σ_x| the input guarantees against every admissible disturbance is
2 ω² (ū − w̄) Δx, reached by the bang-bang torque τ_y = τ_max sign(σ_x) against the
disturbance τ_d,y = −d_max sign(σ_x).

Invariant bundle. B(ε) = {|σ_x| ≤ ε}. On its boundary σ_x = ±ε the torque τ_y = ±τ_max
against the worst disturbance gives dσ_x/dx = ∓2ω²(ū − w̄): σ_x moves inwards at the rate
``inward_rate`` = 2ω²(ū − w̄) iff ū > w̄, and B(ε) is invariant (Def. 2) under the recovery law
below for every admissible disturbance exactly then; with ū ≤ w̄ no state is in the invariant
bundle (``in_invariant`` = 0).

Recoverability bundle. Let x_s be the step's switch position (the step ends there, ζ_f) and ζ̄
the phase increment (both in metres of sagittal CoM travel). A state at phase x returns into
B(ε) within ζ̄ and before the step ends, whatever the disturbance, iff

    |σ_x| ≤ ρ(x) := ε + 2 ω² (ū − w̄) · min(ζ̄, x_s − x),                      (B2)

and ẋ stays positive on the way (phase progression stays monotonic). Along the recovery under
the worst disturbance ẋ² = E_x* + σ_x(x') + ω²(x' − x_f)²; for σ_x < −ε the recovery raises
σ_x at the rate 2ω²(ū − w̄) of (B1) until it enters B(ε) at x_B, and ẋ² is smallest at
x' = x_f − (ū − w̄) (clamped to [x, x_B]); inside B(ε) the law against the disturbance keeps
σ_x ≥ min(max(σ_x, −ε), −ε w̄/ū), and ẋ² is smallest at x' = x_f (clamped to [x_B, x_s]).
Both minima are checked in closed form. R(B(ε), ρ) is the set (B2); its
width ρ shrinks to ε at the end of the step, and to ε everywhere as w̄ → ū.

Recovery law. τ_y = τ_max · sat(σ_x / ε): full torque outside B(ε) (so it realizes (B2)
against every admissible disturbance), proportional inside (without disturbance σ_x decays
exponentially in phase, dσ_x/dx = −2ω²ū σ_x/ε; a constant disturbance holds it at
|σ_x| ≤ ε w̄/ū, inside B(ε)).

Lateral direction. E_y = ẏ² − ω²(y − y_f)² is likewise constant along torque-free lateral
curves; σ_y = E_y − E_y* with E_y* the nominal curve's value. Here
dσ_y/dt = 2 ω² ẏ (τ_x + τ_d,x) / (m g): the rate depends on ẏ, which changes sign at the
lateral turning point, so the lateral bundle is evaluated in time: B_y(ε) = {|σ_y| ≤ ε},
invariant under τ_x = −τ_max sat(σ_y/ε) sign(ẏ) by the same boundary argument when ū > w̄, and
R_y is the set of states for which the pointwise-greedy torque τ_x = −τ_max sign(σ_y ẏ),
opposed by the disturbance τ_d,x = +d_max sign(σ_y ẏ) (the net authority ū − w̄), applied in
closed form over the remaining time T (piecewise constant with at most one switch, at ẏ = 0),
ends with |σ_y| ≤ ε.

Module cache: every Function here takes no argument, a symbolic constant built once; the robot
and plan enter as its inputs.
"""

from __future__ import annotations

from functools import cache

import casadi as ca

__all__ = [
    "lateral_bundles",
    "lateral_recovery_torque",
    "orbital_deviation",
    "sagittal_bundles",
    "sagittal_recovery_torque",
]


@cache
def orbital_deviation() -> ca.Function:
    """σ = ṡ² − ω²(s − s_f)² − E* for one direction (sagittal or lateral).

    Inputs: ``s`` [m], ``ds`` [m/s], ``s_foot`` [m], ``omega`` [1/s], ``energy_nominal``
    E* [m²/s²]. Output: ``sigma`` [m²/s²].
    """
    s, ds, sf, w, e = (ca.SX.sym(n) for n in ("s", "ds", "s_foot", "omega", "energy_nominal"))
    sigma = ds**2 - w**2 * (s - sf) ** 2 - e
    return ca.Function("orbital_deviation", [s, ds, sf, w, e], [sigma],
                       ["s", "ds", "s_foot", "omega", "energy_nominal"], ["sigma"])


@cache
def sagittal_bundles() -> ca.Function:
    """Membership of a sagittal CoM state in B(ε) and R(B(ε), ρ) (Eqs. B1–B2).

    Inputs: ``x`` [m], ``dx`` [m/s], ``x_foot`` [m], ``omega`` [1/s], ``apex_velocity``
    ẋ_apex [m/s], ``x_switch`` x_s [m], ``epsilon`` ε [m²/s²], ``u_max`` ū = τ_max/(m g) [m],
    ``recovery_phase`` ζ̄ [m], ``w_max`` w̄ = d_max/(m g) [m].

    Outputs: ``sigma`` σ_x [m²/s²], ``in_invariant`` (1/0: |σ_x| ≤ ε and B(ε) invariant,
    ū > w̄), ``rho`` ρ(x) [m²/s²], ``in_recoverable`` (1/0, includes the positive-velocity
    condition), ``min_speed2`` the smallest ẋ² along the recovery up to x_s under the worst
    disturbance [m²/s²], ``inward_rate`` 2ω²(ū − w̄), the guaranteed dσ/dx towards B(ε) on its
    boundary [m/s²].
    """
    x, dx, xf, w, va, xs, eps, u_in, zb, wm = (ca.SX.sym(n) for n in (
        "x", "dx", "x_foot", "omega", "apex_velocity", "x_switch", "epsilon", "u_max",
        "recovery_phase", "w_max"))
    um = ca.fmax(u_in - wm, 0)  # the authority left against the worst disturbance
    sigma = orbital_deviation()(x, dx, xf, w, va**2)
    reach = ca.fmax(ca.fmin(zb, xs - x), 0)
    rho = eps + 2 * w**2 * um * reach
    # Speed along the recovery under the worst disturbance (module docstring). Phase 1, outside
    # B(ε) with σ < −ε: σ(x') = σ + 2ω²(ū − w̄)(x' − x) until it reaches −ε at x_B; ẋ² =
    # E* + σ(x') + ω²(x' − x_f)² is smallest at x' = x_f − (ū − w̄) clamped to [x, x_B].
    # Phase 2, inside B(ε) from x_B to x_s: the law against the disturbance keeps
    # σ ≥ min(max(σ, −ε), −ε w̄/ū) (the disturbance can hold σ at −ε w̄/ū), and ẋ² is smallest
    # at x' = x_f clamped to [x_B, x_s].
    slow = sigma < -eps
    x_b = ca.if_else(slow, ca.fmin(x + (-eps - sigma) / (2 * w**2 * ca.fmax(um, 1e-12)), xs), x)
    x_1 = ca.fmin(ca.fmax(xf - um, x), x_b)
    speed_1 = ca.if_else(slow, va**2 + sigma + 2 * w**2 * um * (x_1 - x) + w**2 * (x_1 - xf) ** 2,
                         dx**2)
    floor = ca.fmin(ca.fmax(sigma, -eps), -eps * wm / ca.fmax(u_in, 1e-12))
    x_2 = ca.fmin(ca.fmax(xf, x_b), ca.fmax(xs, x_b))
    speed_2 = va**2 + floor + w**2 * (x_2 - xf) ** 2
    min_speed2 = ca.fmin(dx**2, ca.fmin(speed_1, speed_2))
    invariant = u_in > wm
    in_b = ca.logic_and(ca.fabs(sigma) <= eps, invariant)
    in_r = ca.logic_and(ca.logic_and(ca.fabs(sigma) <= rho, min_speed2 > 0),
                        ca.logic_and(dx > 0, invariant))
    return ca.Function("sagittal_bundles", [x, dx, xf, w, va, xs, eps, u_in, zb, wm],
                       [sigma, in_b, rho, in_r, min_speed2, 2 * w**2 * (u_in - wm)],
                       ["x", "dx", "x_foot", "omega", "apex_velocity", "x_switch", "epsilon",
                        "u_max", "recovery_phase", "w_max"],
                       ["sigma", "in_invariant", "rho", "in_recoverable", "min_speed2",
                        "inward_rate"])


@cache
def sagittal_recovery_torque() -> ca.Function:
    """The recovery law τ_y = τ_max sat(σ_x/ε) that realizes R (module docstring).

    Inputs: ``sigma`` [m²/s²], ``epsilon`` [m²/s²], ``tau_max`` [N·m]. Output: ``tau_y`` [N·m].
    """
    sigma, eps, tm = ca.SX.sym("sigma"), ca.SX.sym("epsilon"), ca.SX.sym("tau_max")
    tau = tm * ca.fmin(ca.fmax(sigma / eps, -1), 1)
    return ca.Function("sagittal_recovery_torque", [sigma, eps, tm], [tau],
                       ["sigma", "epsilon", "tau_max"], ["tau_y"])


@cache
def lateral_recovery_torque() -> ca.Function:
    """The lateral recovery law τ_x = −τ_max sat(σ_y/ε) sign(ẏ).

    Inputs: ``sigma`` [m²/s²], ``dy`` [m/s], ``epsilon`` [m²/s²], ``tau_max`` [N·m].
    Output: ``tau_x`` [N·m].
    """
    sigma, dy = ca.SX.sym("sigma"), ca.SX.sym("dy")
    eps, tm = ca.SX.sym("epsilon"), ca.SX.sym("tau_max")
    tau = -tm * ca.fmin(ca.fmax(sigma / eps, -1), 1) * ca.sign(dy)
    return ca.Function("lateral_recovery_torque", [sigma, dy, eps, tm], [tau],
                       ["sigma", "dy", "epsilon", "tau_max"], ["tau_x"])


def _lateral_flow(y0: ca.SX, dy0: ca.SX, yf: ca.SX, w: ca.SX, t: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Torque-free lateral flow about an (effective) foot y_f."""
    ch, sh = ca.cosh(w * t), ca.sinh(w * t)
    return yf + (y0 - yf) * ch + dy0 / w * sh, w * (y0 - yf) * sh + dy0 * ch


@cache
def lateral_bundles() -> ca.Function:
    """Membership of a lateral CoM state in B_y(ε) and R_y (module docstring).

    Inputs: ``y`` [m], ``dy`` [m/s], ``y_foot`` [m], ``omega`` [1/s], ``energy_nominal``
    E_y* [m²/s²], ``time_left`` T [s], ``epsilon`` [m²/s²], ``u_max`` ū [m], ``w_max`` w̄ [m].

    Outputs: ``sigma`` σ_y, ``in_invariant`` (|σ_y| ≤ ε and ū > w̄), ``sigma_end`` σ_y after
    the greedy recovery over T against the worst disturbance, ``in_recoverable``.
    """
    y, dy, yf, w, e, T, eps, u_in, wm = (ca.SX.sym(n) for n in (
        "y", "dy", "y_foot", "omega", "energy_nominal", "time_left", "epsilon", "u_max",
        "w_max"))
    um = ca.fmax(u_in - wm, 0)  # net authority of the greedy torque against the disturbance
    dev = orbital_deviation()
    sigma = dev(y, dy, yf, w, e)
    # Greedy torque τ_x = −τ_max sign(σ ẏ): ÿ = ω²(y − y_f − ū sign(σ ẏ)), an effective foot.
    s1 = ca.sign(sigma) * ca.sign(dy)
    yf1 = yf + um * s1
    # Time at which ẏ reaches zero under segment 1 (tanh(ωt) = −ẏ0 / (ω (y0 − y_f'))).
    denom = w * (y - yf1)
    ratio = ca.if_else(ca.fabs(denom) > 1e-12, -dy / ca.if_else(denom == 0, 1, denom), 2)
    has_turn = ca.logic_and(ratio > 0, ratio < 1)
    t_turn = ca.if_else(has_turn, ca.atanh(ca.fmin(ca.fmax(ratio, 0), 1 - 1e-15)) / w, T + 1)
    t1 = ca.fmin(t_turn, T)
    y1, dy1 = _lateral_flow(y, dy, yf1, w, t1)
    sig1 = dev(y1, dy1, yf, w, e)
    # Segment 2 (after the turning point ẏ changes sign, so does the greedy torque).
    yf2 = yf - um * s1
    y2, dy2 = _lateral_flow(y1, dy1, yf2, w, T - t1)
    sig2 = dev(y2, dy2, yf, w, e)
    # Stop pushing once inside: if the greedy path crossed |σ| ≤ ε it ends there (|σ| ≤ ε).
    crossed1 = ca.logic_or(ca.fabs(sig1) <= eps, ca.sign(sig1) != ca.sign(sigma))
    sig_end = ca.if_else(ca.fabs(sigma) <= eps, sigma,
                         ca.if_else(crossed1, ca.fmin(ca.fabs(sig1), eps) * ca.sign(sigma),
                                    ca.if_else(ca.sign(sig2) != ca.sign(sigma), 0, sig2)))
    invariant = u_in > wm
    in_b = ca.logic_and(ca.fabs(sigma) <= eps, invariant)
    in_r = ca.logic_and(ca.fabs(sig_end) <= eps, invariant)
    return ca.Function("lateral_bundles", [y, dy, yf, w, e, T, eps, u_in, wm],
                       [sigma, in_b, sig_end, in_r],
                       ["y", "dy", "y_foot", "omega", "energy_nominal", "time_left", "epsilon",
                        "u_max", "w_max"],
                       ["sigma", "in_invariant", "sigma_end", "in_recoverable"])
