r"""The supervisor's per-tick work as one native call: classification and disturbance detection.

Every control tick the re-planning supervisor (:class:`~phasewalk.sim.supervisor.Replanner`)

1. forms the measured CoM state (p_H + δ, ṗ_H) from the floating-base coordinates
   (``NominalTrajectory.com_state``),
2. classifies it with the hybrid automaton H_PSP (:func:`~phasewalk.planner.automaton.
   classifier`: the step's domain, σ_x, ρ(x), the sagittal and lateral regions, finished),
3. updates the impulsive-disturbance detector on the hip velocity: with Δv_i = v_H(t_i) −
   v_H(t_{i−1}), a jump J = Δv_i − Δv_{i−1} with ‖J‖ > ``detection_threshold`` is detected,
   and the tick of a detected jump does not become the trend (Δv_{i−1} is kept).

:func:`monitor_function` is all three as one ``casadi.Function`` (the classifier's expressions
inlined), and :class:`TickMonitor` evaluates it in preallocated memory, one Python-to-native
crossing per tick instead of three numpy expressions, a classifier call and the Python of the
detector. The detector's memory (Δv_{i−1}, v_{i−1} and whether each exists) is an input and an
output of the call: :class:`TickMonitor` only copies it back. Same numbers as the Python path
(``tests/test_monitor.py``: the classification and the detections of a pushed walk's ticks).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from phasewalk.planner.automaton import Automaton, Classification, Region, classifier

__all__ = ["MONITOR_OUTPUTS", "TickMonitor", "TickView", "monitor_function"]

MONITOR_OUTPUTS = ("position", "sigma", "rho", "sagittal", "lateral", "sigma_lateral",
                   "finished", "jumped", "jump_x", "jump_y", "jump_z", "prev_v_x", "prev_v_y",
                   "prev_v_z", "prev_dv_x", "prev_dv_y", "prev_dv_z", "has_v", "has_dv")
"""The entries of the monitor Function's output ``out`` (its last eight are the detector's
memory after the tick, laid out as the input ``x[7:15]`` it is copied back to)."""

_STATE = 15
"""Length of the monitor's input ``x``: t, p_H (3), v_H (3), v_{i−1} (3), Δv_{i−1} (3),
has v_{i−1}, has Δv_{i−1}."""


def monitor_function(n_steps: int) -> ca.Function:
    r"""Classification and detection of one tick for a plan of ``n_steps`` steps.

    Args:
        n_steps: N, the plan's number of steps.

    Returns:
        Function ``monitor``: inputs ``x`` (15: t [s], p_H [m] (3), v_H [m/s] (3),
        v_{i−1} (3), Δv_{i−1} (3), has v_{i−1} and has Δv_{i−1} as 0/1), ``offset`` δ [m]
        (3), ``table`` (N × 8, the automaton's), ``epsilon`` [m²/s²], ``u_max`` [m],
        ``recovery_phase`` [m], ``w_max`` [m], ``threshold`` [m/s]; output ``out`` (19,
        :data:`MONITOR_OUTPUTS`): the classifier's seven outputs for the CoM state
        (p_H + δ, v_H), then ``jumped`` (0/1), the jump J (3, zero when not detected), and the
        detector's memory after the tick (v_i, Δv_i, has v, has Δv: ``x[7:15]``'s layout).
    """
    x = ca.SX.sym("x", _STATE)
    offset = ca.SX.sym("offset", 3)
    table = ca.SX.sym("table", n_steps, 8)
    eps, um, zb, wm = (ca.SX.sym(n) for n in ("epsilon", "u_max", "recovery_phase", "w_max"))
    threshold = ca.SX.sym("threshold")
    t, p, v = x[0], x[1:4], x[4:7]
    prev_v, prev_dv, has_v, has_dv = x[7:10], x[10:13], x[13], x[14]
    state = ca.vertcat(p + offset, v)
    classes = classifier(n_steps)(t, state, table, eps, um, zb, wm)
    dv = v - prev_v
    jump = dv - prev_dv
    jumped = ca.logic_and(ca.logic_and(has_v, has_dv), ca.norm_2(jump) > threshold)
    trend = ca.if_else(jumped, prev_dv, dv)  # a detected jump does not become the trend
    new_dv = ca.if_else(has_v, trend, prev_dv)
    new_has_dv = ca.logic_or(has_v, has_dv)
    out = ca.vertcat(*classes, jumped, ca.if_else(jumped, jump, ca.DM.zeros(3)), v, new_dv,
                     1, new_has_dv)
    return ca.Function("monitor", [x, offset, table, eps, um, zb, wm, threshold], [out],
                       ["x", "offset", "table", "epsilon", "u_max", "recovery_phase", "w_max",
                        "threshold"], ["out"])


@dataclass(frozen=True, slots=True)
class TickView:
    """What one tick's monitor call found (the per-tick fields, as plain numbers).

    Attributes:
        position: 0-based position of the step whose domain holds the state.
        region: Region code of the worse of the sagittal and lateral regions (0 invariant,
            1 recoverable, 2 outside).
        finished: Whether the state is past the plan's last guard.
        jumped: Whether a velocity jump was detected this tick.
        jump: The detected jump J [m/s] (3) (zero when none).
        values: The call's whole output (:data:`MONITOR_OUTPUTS`).
    """

    position: int
    region: int
    finished: bool
    jumped: bool
    jump: tuple[float, float, float]
    values: tuple[float, ...]


class TickMonitor:
    """:func:`monitor_function` of one automaton, in preallocated memory.

    Args:
        fn: ``monitor_function(len(automaton.domains))``.
        automaton: The automaton whose table and bundle settings are bound.
        offset: The CoM offset δ of the nominal's hip references [m] (3).
        threshold: The detector's threshold [m/s].
    """

    __slots__ = ("_args", "_buf", "_call", "_out", "_x", "automaton", "offset")

    def __init__(self, fn: ca.Function, automaton: Automaton, offset: np.ndarray,
                 threshold: float) -> None:
        self.automaton = automaton
        self.offset = np.array(offset, float)
        self._x = np.zeros(_STATE)
        table = np.ascontiguousarray(np.array(automaton.table).T)  # column-major for casadi
        args = [self._x, self.offset, table, np.array([automaton.epsilon]),
                np.array([automaton.u_max]), np.array([automaton.recovery_phase]),
                np.array([automaton.w_max]), np.array([float(threshold)])]
        self._out = np.zeros(len(MONITOR_OUTPUTS))
        self._buf, self._call = fn.buffer()
        for i, a in enumerate(args):
            self._buf.set_arg(i, memoryview(a))
        self._buf.set_res(0, memoryview(self._out))
        self._args = args  # the bound arrays stay alive with the buffer

    def forget(self, velocity: bool, trend: bool) -> None:
        """Forget the detector's previous velocity v_{i−1} and/or trend Δv_{i−1}."""
        if velocity:
            self._x[13] = 0.0
        if trend:
            self._x[14] = 0.0

    def carry(self, other: TickMonitor) -> None:
        """Take over another monitor's detector memory (a hand-over to a new automaton)."""
        self._x[7:15] = other._x[7:15]

    @property
    def previous(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The detector's memory (v_{i−1}, Δv_{i−1}) [m/s] (views; None where there is none)."""
        x = self._x
        return (x[7:10] if x[13] else None), (x[10:13] if x[14] else None)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, detect: bool) -> TickView:
        """Classify (t, q, v) and, when ``detect``, update the detector (else its memory
        stays as it was and no jump is reported).

        Args:
            t: Time [s].
            q: Configuration (12) (its base position is used).
            v: Velocity (12) (its base velocity is used).
            detect: Whether the detector runs this tick.
        """
        x = self._x
        x[0] = t
        x[1:4] = q[0:3]
        x[4:7] = v[0:3]
        self._call()
        out = self._out.tolist()
        if detect:
            x[7:15] = self._out[11:19]
        return TickView(int(out[0]), int(max(out[3], out[4])), out[6] != 0.0,
                        detect and out[7] != 0.0, (out[8], out[9], out[10]), tuple(out))

    def classification(self, view: TickView) -> Classification:
        """The :class:`~phasewalk.planner.automaton.Classification` of a tick's view."""
        pos, sig, rho, rx, ry, sig_y, done = view.values[:7]
        d = self.automaton.domains[int(pos)]
        sag, lat = Region(int(rx)), Region(int(ry))
        return Classification(d.step, d.mode, Region(max(sag.value, lat.value)), sag, lat,
                              sig, rho, sig_y, bool(done))
