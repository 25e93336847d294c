"""The re-plan path through the generated chains of :mod:`phasewalk.trajectory.chain`.

:func:`run_chained` is ``nominal._run`` (Algorithm 2 for a run of plan steps) through a
:class:`~phasewalk.trajectory.chain.ChainedAlgorithm2`: it packs the steps' parameters from
the plan as ``_run`` does, makes one call per chunk of steps, accepts a step when it is
certified (the KKT tolerances of :meth:`Algorithm2.solve`), keeps its sole heights and its
swing is within reach, and hands every step from the first one it does not accept on to
``_run``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from phasewalk.buffered import call_once as _call
from phasewalk.exceptions import UnreachableError
from phasewalk.kkt import certify
from phasewalk.model import Biped
from phasewalk.packing import Packer, unpack
from phasewalk.planner import Plan
from phasewalk.problem import Trajectory
from phasewalk.trajectory.algorithm2_nlp import EVALUATION, REACH_PHASES, pack_parameters
from phasewalk.trajectory.algorithm2_solver import (
    COMPLEMENTARITY_TOL,
    PRIMAL_TOL,
    STATIONARITY_TOL,
    Touchdown,
)
from phasewalk.trajectory.chain import (
    _N_OUT,
    _N_STEP,
    CURVES,
    STEP_INPUTS,
    STEP_OUTPUTS,
    ChainedAlgorithm2,
)
from phasewalk.trajectory.chain_ipopt import IpoptChain
from phasewalk.trajectory.clearance import step_clearance
from phasewalk.trajectory.nominal import (
    StepRecord,
    _check_reach,
    _ground,
    _landing_foot,
    _next_com_velocity,
    _run,
    aware_window_height,
)
from phasewalk.trajectory.output_functions import STEP_REFERENCE, com_samples

__all__ = ["run_chained"]

_STEP = Packer(STEP_INPUTS, "chain inputs")
_THETA = Packer(STEP_REFERENCE, "chain inputs theta")
_NO_CURVES = {name: np.zeros(n) for name, n in CURVES}  # unread


def _pack_step(plan: Plan, i: int, biped: Biped, settings: Trajectory, offset: np.ndarray,
               lift: np.ndarray, lift_v: np.ndarray, partial_lift: tuple[float, float] | None,
               patches: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Plan step i's parameter vector p, sole data, θ_k without its curves (the entries
    ``p``, ``sole``, ``theta`` of ``STEP_INPUTS``), landing foothold, target velocity and
    t_p − ζ_{k−1}, as ``nominal._run`` packs them (``lift_v`` the lift-off swing velocity, a
    placeholder for a chained step after the first, whose chain fills in its
    predecessor's)."""
    s = plan.steps[i]
    landing = _landing_foot(plan, i)
    sw = np.array(s.switch_state)
    sw[:3] -= offset
    target = _next_com_velocity(plan, i)
    clear, window = step_clearance(lift, s.foot[2], landing, s.t_start, s.t_end,
                                   settings.clearance, partial_lift)
    aware = partial_lift is None
    # SoleGround.of's test: the swing passes patches of more than one height
    reach = biped.foot.length
    lo, hi = min(lift[0], landing[0]) - reach, max(lift[0], landing[0]) + reach
    under = patches[(patches[:, 1] > lo) & (patches[:, 0] < hi), 2]
    has_sole = under.size > 0 and np.ptp(under) != 0.0
    if has_sole and aware:
        clear = aware_window_height(float(lift[2]), float(landing[2])) + settings.clearance
    hips = com_samples(s, [s.t_start + ph * s.duration for ph in REACH_PHASES]) - offset
    p = pack_parameters(com_position=sw[:3], com_velocity=sw[3:], next_com_velocity=target,
                        stance_ankle=s.foot, landing=landing, lift_off=lift,
                        lift_off_velocity=lift_v, duration=s.duration, clear_height=clear,
                        hip_samples=hips, clearance_window=window,
                        touchdown_slope=settings.max_touchdown_slope)
    data = np.array([1.0 if has_sole else 0.0, lift[0], lift_v[0], landing[0], s.duration,
                     1.0 if aware else 0.0])
    tp = settings.upright_fraction * (s.t_end - s.t_start)
    x = s.start_state
    theta = _THETA({"t_start": s.t_start, "t_end": s.t_end, "t_upright": s.t_start + tp,
                    "com_start": (x[0], x[1], x[3], x[4]), "omega": s.omega, "foot": s.foot,
                    "surface": s.surface, "com_offset": offset, **_NO_CURVES})
    return p, data, theta, landing, target, tp


def run_chained(chained: ChainedAlgorithm2, plan: Plan, biped: Biped, settings: Trajectory,
                offset: np.ndarray, start: int, lift: np.ndarray, lift_v: np.ndarray,
                trunk0: np.ndarray, trunk_v: np.ndarray, touchdown: Touchdown,
                first_lift: tuple[float, float] | None = None, stop: int | None = None,
                guesses: dict[int, np.ndarray] | None = None, ground: np.ndarray | None = None,
                guess_velocities: int | None = None,
                guess_multipliers: Mapping[int, tuple[np.ndarray, np.ndarray]] | None = None
                ) -> list[StepRecord]:
    """``nominal._run`` (same arguments, the solver being ``chained``) through the generated
    chains (module docstring): the steps it accepts, then ``_run`` from the first it does not.
    An :class:`~phasewalk.trajectory.chain_ipopt.IpoptChain` (an ``nlpsol`` solver) starts
    the steps at their guess from ``guess_multipliers`` as ``_run`` does; a generated chain
    takes none.

    Raises:
        UnreachableError, TrajectoryError: As ``_run`` (raised by it).
    """
    end = len(plan.steps) if stop is None else min(stop, len(plan.steps))
    gr = _ground(plan) if ground is None else ground
    cached = chained.tail(gr, settings, biped.foot.length)
    lengths = sorted({n for _, n in chained.chains}, reverse=True)

    def rest(i: int, first: tuple[float, float] | None) -> list[StepRecord]:
        gv = None if guess_velocities is None else max(guess_velocities - (i - start), 0)
        return _run(plan, biped, settings, offset, i, lift, lift_v, trunk0, trunk_v, touchdown,
                    chained.solvers, first_lift=first, stop=stop, guesses=guesses,
                    ground=ground, guess_velocities=gv, guess_multipliers=guess_multipliers)

    if (touchdown is not Touchdown.OPTIMAL or guesses is None or cached is None
            or any(plan.steps[i].index not in guesses for i in range(start, end))):
        return rest(start, first_lift)
    patches, tail = cached
    cold_v = np.array([0.0, 0.0, -settings.min_touchdown_speed])
    records: list[StepRecord] = []
    i = start
    while i < end:
        n = next(m for m in lengths if m <= end - i)
        fn = chained.chains[(plan.steps[i].stance, n)]
        inputs = chained.inputs(n, tail)  # the chain's buffer, its steps written below
        meta = []
        starts: list[tuple[np.ndarray, np.ndarray] | None] = []
        for j in range(i, i + n):
            s = plan.steps[j]
            step_lift = lift if j == i else np.array(plan.steps[j - 1].foot)
            partial = first_lift if j == start else None
            p, sole, theta, landing, target, tp = _pack_step(
                plan, j, biped, settings, offset, step_lift, lift_v if j == i else np.zeros(3),
                partial, patches)
            guess = guesses[s.index]
            at_guess = guess_velocities is None or j - start < guess_velocities
            x0 = guess if at_guess else np.r_[cold_v, guess[3:]]
            _STEP.into(inputs, {
                "p": p, "x0": x0, "v0": guess[:3], "sole": sole, "theta": theta,
                "trunk0": trunk0, "trunk_rate": trunk_v, "tp": tp,
                "at_old": 1.0 if at_guess else 0.0}, (j - i) * _N_STEP)
            meta.append((landing, target))
            starts.append(guess_multipliers.get(s.index) if at_guess and partial is None
                          and guess_multipliers else None)
        ipopt = isinstance(fn, IpoptChain)  # a solver's own statuses and multipliers
        out = fn(inputs, starts) if ipopt else _call(fn, inputs)
        for j in range(i, i + n):
            o = out[(j - i) * _N_OUT:(j - i + 1) * _N_OUT]
            rec = _record(plan, j, biped, settings, offset, o, touchdown, *meta[j - i],
                          status=fn.statuses[j - i] if ipopt else None,
                          multipliers=fn.multipliers[j - i] if ipopt else None)
            if rec is None:
                return records + rest(j, first_lift if j == start else None)
            records.append(rec)
            lift, lift_v = np.array(plan.steps[j].foot), rec.post_swing_velocity.copy()
            trunk0, trunk_v = np.zeros(3), rec.post_trunk_rate.copy()
        i += n
    return records


def _record(plan: Plan, j: int, biped: Biped, settings: Trajectory, offset: np.ndarray,
            o: np.ndarray, touchdown: Touchdown, landing: np.ndarray, target: np.ndarray,
            status: str | None = None,
            multipliers: tuple[np.ndarray, np.ndarray] | None = None) -> StepRecord | None:
    """Plan step j's record from its chained output ``o``, or None when the step is not
    accepted (uncertified, its sole heights not kept, or its swing out of reach);
    ``status``: the solver's own status to record (else the certificate's), ``multipliers``
    its multipliers (lam_x, lam_g)."""
    out = unpack(STEP_OUTPUTS, o)
    x, p, e = out["x"], out["p"], unpack(EVALUATION, out["evaluation"])
    (primal, dual, comp), (kept,) = out["certificate"], out["kept"]
    ok, cert_status = certify(lambda *_: (primal, dual, comp), {"x": None, "lam_x": None,
                                                         "lam_g": None},
                         {k: None for k in ("p", "lbx", "ubx", "lbg", "ubg")},
                         primal_tol=PRIMAL_TOL, dual_tol=STATIONARITY_TOL,
                         complementarity_tol=COMPLEMENTARITY_TOL)
    if not ok or kept != 1.0:
        return None
    status = status if status is not None else cert_status
    s = plan.steps[j]
    curves = unpack(CURVES, out["curves"])
    rec = StepRecord(s.index, s.stance, s.t_start, s.t_end,
                     s.t_start + settings.upright_fraction * (s.t_end - s.t_start),
                     np.array(s.foot), landing,
                     curves["swing_control"].reshape((3, -1), order="F"),
                     curves["trunk_control"].reshape((3, -1), order="F"), x[:3].copy(), target,
                     e["post_velocity"].copy(), float(e["residual"][0]), e["impulse"].copy(),
                     e["q"].copy(), e["v_minus"].copy(), e["v_plus"].copy(), touchdown, status,
                     offset, p.copy(), s, multipliers)
    if out["reach"][0] != 1.0:  # not certainly within reach: the exact check decides
        try:
            _check_reach(biped, rec)
        except UnreachableError:
            return None
    return rec
