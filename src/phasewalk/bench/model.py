"""Benchmarks of the full-order model: one evaluation of M, h and the stance Jacobian.

Each symbolic source's ``casadi.Function`` (called from Python with ``casadi.DM`` inputs) is
timed beside Pinocchio's numeric call for the same quantity, in the same run.
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np
import pinocchio as pin

from phasewalk.bench.core import Row, time_call
from phasewalk.model import BipedFrame, available_sources, load_biped
from phasewalk.problem import Stance

__all__ = ["suite"]


def suite(quick: bool) -> list[Row]:
    """Time M(q), h(q, v) and the stance-ankle Jacobian per source beside Pinocchio numerics.

    Args:
        quick: Fewer repeats (for CI smoke runs).
    """
    repeats, number = (15, 20) if quick else (60, 200)
    rng = np.random.default_rng(0)
    q = np.concatenate([rng.uniform(-0.3, 0.3, 6), [0.1, -0.4, 0.8, -0.1, 0.2, 0.5]])
    v = rng.uniform(-1.0, 1.0, 12)
    q_dm, v_dm = ca.DM(q), ca.DM(v)
    rows: list[Row] = []
    for kind in available_sources():
        biped = load_biped(source=kind)
        model, data = biped.model, biped.model.createData()
        fid = biped.frame_id(BipedFrame.ankle(Stance.LEFT))
        mass, nle = biped.mass_matrix(), biped.nonlinear_effects()
        jac = biped.stance_constraint(Stance.LEFT)

        def pin_jacobian() -> np.ndarray:
            pin.computeJointJacobians(model, data, q)
            return pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)

        cases: list[tuple[str, Callable[[], object], str, Callable[[], object]]] = [
            ("M(q)", lambda: mass(q_dm), "pin.crba", lambda: pin.crba(model, data, q)),
            ("h(q, v)", lambda: nle(q_dm, v_dm), "pin.nonLinearEffects",
             lambda: pin.nonLinearEffects(model, data, q, v)),
            ("stance Jacobian J_p, J̇_p v, J_ω", lambda: jac(q_dm, v_dm),
             "pin.computeJointJacobians + getFrameJacobian", pin_jacobian),
        ]
        for figure, fn, baseline, ref in cases:
            rows.append(Row(
                figure=f"{figure}, {kind.value} casadi.Function",
                timing=time_call(fn, repeats=repeats, number=number),
                baseline=baseline,
                baseline_timing=time_call(ref, repeats=repeats, number=number)))
    return rows
