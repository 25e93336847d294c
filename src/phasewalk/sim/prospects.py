r"""Predicted prospects of a plan on the full-order robot, from the measured state.

Whether to adopt a re-plan (issue 21) is decided by predicting, for the plan in effect and for
the re-plan alike, what tracking its references from the measured state (q, v) at time t asks
of the robot over the steps the re-plan changes (k .. k+H):

* the CoM: the measured CoM state flows by the PIPM (Eq. 4, torque-free) about the plan's
  feet, switching at its landing instants (the sole's centre of pressure can shift the flow a
  little; the footholds decide where it goes): a plan whose feet do not catch the disturbed
  state shows it as a hip that runs away from them. The hip outputs follow it (p_CoM − δ);
* the trunk and swing outputs: their error y = r(q) − p(t), ẏ = J_r v − ṗ(t) at t decays under
  the linearizing law, ÿ = −K_P y − K_D ẏ (Section 5.2), over step k; the later steps start on
  their references;
* the predicted outputs p + y (and rates, accelerations) are mapped to the robot: the analytic
  IK gives (q, v) — reach, hip roll, joint limits —, the stance-constrained dynamics give the
  accelerations (J_r v̇ + J̇_r v = p̈ + ÿ, J_p v̇ = −J̇_p v) and the inputs and contact wrench
  they need, M v̇ + h = Sᵀ τ + J_ωᵀ τ_ankle + J_pᵀ f;
* the margins: the smallest distance of a joint to its limit [rad], the smallest centre of
  pressure margin of the sole (L/2 − |CoP_x|, W/2 − |CoP_y|) [m], the friction margin
  μ f_z − ‖f_xy‖ [N] and the hip/knee torque margin [N·m];
* what the ``enforced`` sole cannot give of the contact wrench over step k (where a re-plan's
  references take over from those in effect): as the CoM velocity error it leaves
  (:attr:`Prospect.contact_shortfall`) and, integrated once more, the position error at the
  landing (:attr:`Prospect.landing_drift`), with which step k's pre-impact pose is checked
  for reach again (the hip moved that far along each leg).

:attr:`Prospect.score` folds them into one number (each margin over its scale; the smallest):
the plan whose references ask the least of the robot's limits where it matters most. The
samples of each step are one call of one prebuilt Function per stance and number of samples
(:mod:`phasewalk.sim.prediction_functions`: symbolic, kept on the robot, or generated), so a
prediction costs a few calls (0.6–0.7 ms with the generated ones, measured).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from phasewalk.control import gain_vector
from phasewalk.model import Biped
from phasewalk.planner.keyframes import Plan, StepPlan
from phasewalk.problem import Control, Stance
from phasewalk.sim.contact_demand import contact_ratio, contact_shortfall, lands_within_reach
from phasewalk.sim.prediction_functions import (
    PredictionFunctions,
    generated_samples,
    prediction_sample,
    wrench_function,
)

__all__ = ["COP_SCALE", "FRICTION_SCALE", "JOINT_SCALE", "SAMPLE_COUNTS", "TORQUE_SCALE",
           "PredictionFunctions", "Prospect", "generated_samples", "predict",
           "prediction_sample"]
# PredictionFunctions, generated_samples and prediction_sample live in
# phasewalk.sim.prediction_functions (imported above) and are re-exported here.

JOINT_SCALE = 0.1
"""Joint-limit margin that counts as one unit of score [rad]."""
COP_SCALE = 0.02
"""Centre-of-pressure margin that counts as one unit of score [m]."""
FRICTION_SCALE = 50.0
"""Friction margin that counts as one unit of score [N]."""
TORQUE_SCALE = 20.0
"""Hip/knee torque margin that counts as one unit of score [N·m]."""
COP_SEGMENT = 0.05
"""Longest stretch of the roll-out with one centre of pressure [s]."""
COP_GAIN = 4.0
"""Gain of the roll-out's centre-of-pressure law on the divergent-component error [-]."""
_FIRST = 14  # samples over the current step (dense early: the error decays in ~0.15 s)
_LATER = 6  # samples per later step
SAMPLE_COUNTS = (_FIRST, _LATER, 1)
"""The numbers of samples a prediction evaluates in one call (step k, a later step, one
pre-impact pose checked for reach again): the maps :meth:`PredictionFunctions.prepare` builds
before the loop."""


@dataclass(frozen=True, slots=True)
class Prospect:
    """Predicted margins of tracking a plan from the measured state (module docstring).

    Attributes:
        joint_margin: Smallest distance of a hip/knee joint to its limit [rad] (−inf when a
            predicted pose is out of reach).
        cop_margin: Smallest centre-of-pressure margin of the sole [m].
        friction_margin: Smallest μ f_z − ‖f_xy‖ [N].
        torque_margin: Smallest τ_max − |τ| of the hip/knee joints [N·m].
        until: End of the predicted window [s].
        reach: How long the predicted motion stays within the legs' reach from t [s] (inf
            when it does over the whole window; the margins then cover that part only).
        torque_ratio: Largest |τ_i| / τ_max,i of the hip/knee joints [-].
        contact_ratio: Largest demand on the stance contact over step k before its landing,
            relative to what the ``enforced`` sole gives: max(|CoP_x| / (L/2 − m_x),
            |CoP_y| / (W/2 − m_y), ‖f_xy‖ / (μ f_z)), inf where f_z ≤ 0 (the foot would have
            to pull on the ground) [-]. Above 1 the controller cannot realize the outputs'
            accelerations and their error grows instead.
        contact_shortfall: What the sole cannot give of that demand over step k before its
            landing, as the CoM velocity error it leaves: ∫ (ΔM_x + ΔM_y) / (m h) +
            (ΔF_z + ΔF_xy) / m dt, with ΔM the ankle moments beyond the sole's centre of
            pressure (about the CoM height h above the ankle), ΔF_z the pull (−f_z) the
            ground cannot give and ΔF_xy the force beyond the friction cone [m/s].
        sole_capture: The largest CoM velocity error the sole's centre of pressure can still
            stop in step k, ω (W/2 − m_y): a divergent-component error Δv/ω within the
            sole's lateral reach (the smaller half size) [m/s].
        landing_drift: The position error the shortfall leaves at step k's landing, its
            velocity error integrated over the step [m]; the pre-impact pose is checked with
            the hip moved this far along each leg (a pose out of reach then ends
            :attr:`reach` at the landing).
    """

    joint_margin: float
    cop_margin: float
    friction_margin: float
    torque_margin: float
    until: float
    reach: float = np.inf
    torque_ratio: float = 0.0
    contact_ratio: float = 0.0
    contact_shortfall: float = 0.0
    sole_capture: float = np.inf
    landing_drift: float = 0.0

    def better_than(self, other: Prospect) -> bool:
        """Longer within reach, or as long and a higher :attr:`score`."""
        if self.reach != other.reach:
            return self.reach > other.reach
        return self.score > other.score

    @property
    def score(self) -> float:
        """The smallest margin over its scale (``JOINT_SCALE``, ``COP_SCALE``,
        ``FRICTION_SCALE``, ``TORQUE_SCALE``) [-]; −inf if a pose is out of reach."""
        return float(min(self.joint_margin / JOINT_SCALE, self.cop_margin / COP_SCALE,
                         self.friction_margin / FRICTION_SCALE,
                         self.torque_margin / TORQUE_SCALE))

    def text(self) -> str:
        """One line with the numbers."""
        reach = "" if not np.isfinite(self.reach) else f"out of reach after {self.reach:.3f} s, "
        return (f"{reach}score {self.score:.3g} (joints {self.joint_margin:.3g} rad, CoP "
                f"{1e3 * self.cop_margin:.1f} mm, friction {self.friction_margin:.3g} N, "
                f"torque {self.torque_margin:.3g} N·m; contact {self.contact_ratio:.3g}, "
                f"shortfall {self.contact_shortfall:.3f} m/s, landing drift "
                f"{1e3 * self.landing_drift:.1f} mm)")


def _error(control: Control, y0: np.ndarray, dy0: np.ndarray, tau: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""y, ẏ, ÿ (9×n) of ÿ = −K_P y − K_D ẏ from (y0, ẏ0) after times tau (n), in closed
    form: with α = k_D/2 and β² = α² − k_P, y = e^{−αt} (y0 C + (ẏ0 + α y0) S) and
    ẏ = e^{−αt} (ẏ0 C − (α ẏ0 + k_P y0) S), C = cosh βt, S = sinh(βt)/β (cos, sin for
    β² < 0; 1, t at critical damping, the bundled gains' case)."""
    kp, kd = gain_vector(control.kp)[:, None], gain_vector(control.kd)[:, None]
    t = np.asarray(tau, float)[None, :]
    a = 0.5 * kd
    beta = np.sqrt((a * a - kp).astype(complex))
    bt = beta * t
    c = np.cosh(bt).real
    small = np.abs(beta) < 1e-9
    s = np.where(small, t, (np.sinh(bt) / np.where(small, 1.0, beta)).real)
    e = np.exp(-a * t)
    y0, dy0 = np.asarray(y0, float)[:, None], np.asarray(dy0, float)[:, None]
    y = e * (y0 * c + (dy0 + a * y0) * s)
    dy = e * (dy0 * c - (a * dy0 + kp * y0) * s)
    return y, dy, -kp * y - kd * dy


Reference = Callable[[StepPlan, float], tuple[np.ndarray, np.ndarray, np.ndarray]]
"""(step, t) → (p, ṗ, p̈), e.g. a ``sim.reference.StepReference``."""


def _flow(x: np.ndarray, f: np.ndarray, w: float, tau: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """Positions and rates (2×n) of the PIPM flow of x = (x, y, ẋ, ẏ) about f (2) after tau."""
    ch, sh = np.cosh(w * tau), np.sinh(w * tau)
    pos = f[:, None] + (x[0:2] - f)[:, None] * ch + (x[2:4] / w)[:, None] * sh
    vel = (x[0:2] - f)[:, None] * w * sh + x[2:4, None] * ch
    return pos, vel


def _rollout(plan: Plan, step: int, t: float, com: np.ndarray, ts: np.ndarray,
             index: int, cop: tuple[float, float] = (0.0, 0.0)
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The PIPM flow of the measured CoM state (x, y, ẋ, ẏ at t) over the plan's steps from
    ``step``, evaluated at times ts of step ``index`` (p, ṗ, p̈ as 3×n).

    With ``cop`` (the sole's centre-of-pressure reach, sagittal and lateral [m]) the flow is
    about the foot shifted by the centre of pressure u that tracking the plan asks for: in
    segments of at most :data:`COP_SEGMENT`, u = clip(:data:`COP_GAIN` (ξ − ξ_ref), ±cop),
    with ξ = p + ṗ/ω the divergent component of the flow and ξ_ref the plan's own at the
    segment's start (a saturated law that pulls the CoM back onto the plan, as the
    controller's contact wrench does). A state on the plan gets u = 0; zero ``cop``: the
    point-foot flow.
    """
    x = np.array([com[0], com[1], com[3], com[4]], float)
    lim = np.asarray(cop, float)
    t0 = t
    for s in plan.steps:
        if s.index < step:
            continue
        w, f = s.omega, np.asarray(s.pivot[0:2], float)
        ref0 = np.asarray(s.start_state, float)
        last = s.index == index
        end = float(np.max(ts)) if last else s.t_end
        n_seg = 1 if not lim.any() else max(1, int(np.ceil((end - t0) / COP_SEGMENT)))
        edges = np.linspace(t0, end, n_seg + 1)
        out = np.full((3, 2, len(ts)), np.nan) if last else None
        # each sample to its segment (those outside [t0, end] to the first or last one)
        seg = np.clip(np.searchsorted(edges, ts, side="right") - 1, 0, n_seg - 1)
        for i, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
            u = np.zeros(2)
            if lim.any():
                rp, rv = _flow(np.r_[ref0[0:2], ref0[3:5]], f, w, np.array([a - s.t_start]))
                dev = (x[0:2] + x[2:4] / w) - (rp[:, 0] + rv[:, 0] / w)
                u = np.clip(COP_GAIN * dev, -lim, lim)
            if last:
                sel = seg == i
                if sel.any():
                    pos, vel = _flow(x, f + u, w, ts[sel] - a)
                    out[0][:, sel], out[1][:, sel] = pos, vel  # type: ignore[index]
                    out[2][:, sel] = w**2 * (pos - (f + u)[:, None])  # type: ignore[index]
            pos, vel = _flow(x, f + u, w, np.array([b - a]))
            x = np.r_[pos[:, 0], vel[:, 0]]
        if last:
            assert out is not None
            sa, sb, sc = s.surface
            p, v, acc = out
            return (np.vstack([p, sa * p[0] + sb * p[1] + sc]),
                    np.vstack([v, sa * v[0] + sb * v[1]]),
                    np.vstack([acc, sa * acc[0] + sb * acc[1]]))
        t0 = s.t_end
    raise KeyError(index)


def predict(biped: Biped, control: Control, plan: Plan, reference: Reference, step: int,
            t: float, q: np.ndarray, v: np.ndarray, horizon: int,
            com_offset: np.ndarray | None = None, rollout: bool = True,
            error: bool = True, cop_reach: tuple[float, float] = (0.0, 0.0),
            functions: PredictionFunctions | None = None,
            trace: list[tuple[int, np.ndarray, np.ndarray]] | None = None) -> Prospect:
    """The prospects of tracking ``plan``'s references from (q, v) at t over steps
    ``step`` .. ``step + horizon`` (module docstring).

    Args:
        biped: The robot.
        control: Gains and friction.
        plan: The plan (its steps give windows, stances and feet).
        reference: A ``sim.reference.StepReference`` of the plan's references.
        step: Current step k.
        t: Time of the measured state [s].
        q: Measured configuration (12).
        v: Measured velocity (12).
        horizon: Steps after k to include.
        com_offset: δ of the hip references (None: zero); the measured CoM is
            (q[0:3] + δ, v[0:3]).
        rollout: The hip from the PIPM roll-out of the measured CoM (where the feet take
            it); False: like the other outputs, its error decaying onto the reference (what
            the references demand of the robot).
        error: Include the decaying tracking error of step k (False: the references alone).
        cop_reach: The sole's centre-of-pressure reach (sagittal, lateral) the roll-out may use to
            pull the CoM back onto the plan [m] (:func:`_rollout`); zeros: the point-foot
            flow.
        functions: What the samples are evaluated with (e.g. generated twins); None: the
            symbolic Functions kept on the robot.
        trace: If given, (step index, sample times (n), samples (36×n: q, v, τ, τ_ankle, f))
            of every step evaluated are appended to it (diagnostics).
    """
    steps = [s for s in plan.steps if step <= s.index <= step + horizon]
    cur = steps[0]
    ref = reference
    p0, dp0, _ = ref(cur, t)
    r, jr, _ = biped.output_map(cur.stance)(q, v)
    y0 = np.asarray(r).ravel() - p0
    dy0 = np.asarray(jr @ ca.DM(v)).ravel() - dp0
    delta = np.zeros(3) if com_offset is None else np.asarray(com_offset, float)
    com = np.r_[np.asarray(q[0:3], float) + delta, np.asarray(v[0:3], float)]
    joint, cop, fric, torque, ratio = np.inf, np.inf, np.inf, np.inf, 0.0
    lim = biped.foot
    sole = (lim.length / 2 - control.cop_margin[0], lim.width / 2 - control.cop_margin[1])
    contact, short, drift = 0.0, 0.0, 0.0
    capture = cur.omega * sole[1]

    def fn1(stance: Stance) -> Callable[..., np.ndarray]:
        if functions is None:
            return wrench_function(biped, stance, 1)
        return lambda *a: functions.evaluate(stance, *a)  # the one-sample map, buffered
    # without the sole's law the roll-out is the plain flow: carried from step to step here
    # (what _rollout computes from t for every step again)
    point_flow = not np.any(np.asarray(cop_reach, float))
    start = (t, np.array([com[0], com[1], com[3], com[4]], float))
    for s in steps:
        n = _FIRST if s is cur else _LATER
        lo = t if s is cur else s.t_start
        ts = lo + (s.t_end - lo) * np.linspace(0.0, 1.0, n) ** (2.0 if s is cur else 1.0)
        ts[-1] -= 1e-6
        pr = np.array([ref(s, float(x)) for x in ts])  # (n, 3, 9)
        p, dp, ddp = (pr[:, i, :].T for i in range(3))
        if s is cur and error:
            ey, edy, eddy = _error(control, y0, dy0, ts - t)
            p, dp, ddp = p + ey, dp + edy, ddp + eddy
        if rollout and point_flow:  # the flow about the pivots, one step at a time
            t_s, x_s = start
            pv = np.asarray(s.pivot[0:2], float)
            pos, vel = _flow(x_s, pv, s.omega, ts - t_s)
            sa, sb, sc = s.surface
            acc = s.omega**2 * (pos - pv[:, None])
            p[0:3] = np.vstack([pos, sa * pos[0] + sb * pos[1] + sc]) - delta[:, None]
            dp[0:3] = np.vstack([vel, sa * vel[0] + sb * vel[1]])
            ddp[0:3] = np.vstack([acc, sa * acc[0] + sb * acc[1]])
            end, vend = _flow(x_s, pv, s.omega, np.array([s.t_end - t_s]))
            start = (s.t_end, np.r_[end[:, 0], vend[:, 0]])
        elif rollout:
            hp, hdp, hddp = _rollout(plan, step, t, com, ts, s.index, cop_reach)
            p[0:3], dp[0:3], ddp[0:3] = hp - delta[:, None], hdp, hddp
        if functions is None:
            out = np.asarray(wrench_function(biped, s.stance, n)(p, dp, ddp,
                                                                 np.asarray(s.foot)))
        else:
            out = functions.evaluate(s.stance, p, dp, ddp, np.asarray(s.foot, float))
        if trace is not None:
            trace.append((s.index, ts.copy(), out.copy()))
        bad = ~np.all(np.isfinite(out), axis=0)
        if bad.any():
            first_bad = int(np.argmax(bad))
            if first_bad == 0:
                return Prospect(joint, cop, fric, torque, s.t_end, float(ts[0] - t), ratio,
                                contact, short, capture, drift)
            out, ts = out[:, :first_bad], ts[:first_bad]
        qq, tau, ta, f = out[6:12], out[24:30], out[30:33], out[33:36]
        joint = min(joint, float(np.min(np.minimum(qq - biped.joint_lower[:, None],
                                                   biped.joint_upper[:, None] - qq))))
        fz = f[2]
        if np.any(fz <= 0.0):
            cop = min(cop, -lim.length / 2)
        else:
            cop = min(cop, float(np.min(np.minimum(lim.length / 2 - np.abs(ta[1]) / fz,
                                                   lim.width / 2 - np.abs(ta[0]) / fz))))
        fric = min(fric, float(np.min(control.friction * fz - np.hypot(f[0], f[1]))))
        torque = min(torque, float(np.min(biped.torque_limit[:, None] - np.abs(tau))))
        ratio = max(ratio, float(np.max(np.abs(tau) / biped.torque_limit[:, None])))
        if s is cur:
            # the demand before the landing (the last sample is the pre-impact instant)
            n_in = out.shape[1] - (0 if bad.any() else 1)
            contact = contact_ratio(ta[:, :n_in], f[:, :n_in], sole, control.friction)
            height = out[2, :n_in] + delta[2] - float(s.foot[2])
            short, drift = contact_shortfall(ts[:n_in], ta[:, :n_in], f[:, :n_in], sole,
                                      control.friction, biped.mass, height)
            if not bad.any() and drift > 0.0 and not lands_within_reach(
                    fn1(s.stance), p[:, -1], dp[:, -1], ddp[:, -1], np.asarray(s.foot), drift):
                return Prospect(joint, cop, fric, torque, s.t_end, float(ts[-1] - t), ratio,
                                contact, short, capture, drift)
        if bad.any():
            return Prospect(joint, cop, fric, torque, s.t_end, float(ts[-1] - t), ratio,
                            contact, short, capture, drift)
    return Prospect(joint, cop, fric, torque, steps[-1].t_end, np.inf, ratio, contact, short,
                    capture, drift)
