"""The symbolic tracking terms of Section 5.2 shared by both torque-QP forms.

For stance foot s the outputs y = r(q) − p(t) (Eq. 20) are driven by r̈_des = p̈ − K_P y − K_D ẏ;
:func:`tracking_terms` builds the CasADi symbols and the model terms (M, h, the stance and output
Jacobians) from which :func:`phasewalk.control.qp.build_qp_data` (24 variables) and
:func:`phasewalk.control.condensed.build_condensed_data` (9) assemble their QPs.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from phasewalk.model.biped import Biped
from phasewalk.problem import Stance

__all__ = ["TrackingTerms", "tracking_terms"]


@dataclass(frozen=True, slots=True)
class TrackingTerms:
    """The symbols and symbolic terms both torque-QP forms are built from.

    One home for :func:`build_qp_data` and the condensed
    :func:`~phasewalk.control.condensed.build_condensed_data`.

    Attributes:
        q, v: Configuration [m, rad] (12) and velocity [m/s, rad/s] (12) symbols.
        p, dp, ddp: Nominal outputs p, ṗ, p̈ symbols (9 each).
        kp, kd: K_P [1/s²] and K_D [1/s] diagonal symbols (9 each).
        reg: Regularization λ symbol [-].
        m, h: M(q) (12×12) and h(q, v) (12).
        jp, jdp, jw: Stance ankle Jacobian J_p (3×12), J̇_p v (3), angular Jacobian J_ω (3×12).
        jr: Output Jacobian J_r (9×12).
        y, dy: Output errors r − p and J_r v − ṗ (9 each).
        target: r̈_des − J̇_r v, the output acceleration J_r v̇ must meet (9).
    """

    q: ca.SX
    v: ca.SX
    p: ca.SX
    dp: ca.SX
    ddp: ca.SX
    kp: ca.SX
    kd: ca.SX
    reg: ca.SX
    m: ca.SX
    h: ca.SX
    jp: ca.SX
    jdp: ca.SX
    jw: ca.SX
    jr: ca.SX
    y: ca.SX
    dy: ca.SX
    target: ca.SX


def tracking_terms(biped: Biped, stance: Stance) -> TrackingTerms:
    """The symbolic terms of the tracking law r̈_des = p̈ − K_P y − K_D ẏ for ``stance``."""
    q, v = biped.symbols()
    p, dp, ddp = ca.SX.sym("p", 9), ca.SX.sym("dp", 9), ca.SX.sym("ddp", 9)
    kp, kd, reg = ca.SX.sym("kp", 9), ca.SX.sym("kd", 9), ca.SX.sym("reg")
    jp, jdp, jw = biped.stance_constraint(stance)(q, v)
    r, jr, jdr = biped.output_map(stance)(q, v)
    y = r - p
    dy = jr @ v - dp
    return TrackingTerms(q, v, p, dp, ddp, kp, kd, reg, biped.mass_matrix()(q),
                         biped.nonlinear_effects()(q, v), jp, jdp, jw, jr, y, dy,
                         ddp - kp * y - kd * dy - jdr)
