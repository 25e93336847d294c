r"""Time series, grouped by unit, with units in their names and in the views' titles.

One :class:`SeriesGroup` per view; its entities live under ``series/<key>/…``:

=================  =============================================  ==============
key                lines                                          unit
=================  =============================================  ==============
``position``       hip x, y, z and swing-ankle x, y, z errors     mm
``trunk``          trunk roll, pitch, yaw errors                  mrad
``joint_torque``   the six hip and knee torques                   N·m
``ankle_torque``   the three stance-ankle torques                 N·m
``force``          contact force x, y, z and the weight m g       N
``contact_use``    friction, CoP x, CoP y, yaw: the fraction of   1 = the limit
                   what the sole allows (see below), and the
                   commanded CoP's (``command_margins``)
``joint_range``    the six leg joints in their ranges             −1 lower, +1 upper
``tick``           controller time per tick (QP data + solve)     ms
``residual``       the QP's tracking residual                     m/s², rad/s²
``bundle``         the CoM's region: 0 in B(ε), 1 in R, 2 outside  –
``extra_<name>``   any other per-tick numeric ``SimResult`` array  its field's
=================  =============================================  ==============

Contact use, from the ankle torques τ and the force f with the sole's limits
(``contact_limits``): friction ‖f_xy‖ / (μ f_z); CoP x |τ_y| / (f_z L/2); CoP y
|τ_x| / (f_z W/2); yaw |τ_z − m| / h for the wrench cone's yaw interval m ± h. Each is 1 on
its limit and above 1 beyond it (where the ``assumed`` contact model lets it go). Where the
cone leaves no yaw interval (h ≤ 0: the tangential force and CoP alone exceed it) yaw use is
undefined and drawn as a gap; the events count those ticks as yaw violations.

The scale of each view is set by the walk after the first touchdown (its range is computed
from t ≥ T_1 and the view starts at T_1), so the start-up transient — the initial errors and
the torques that remove them — does not flatten the steady walk; the ``whole run`` views show
the transient.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import rerun as rr

from phasewalk.control.contact_limits import ContactLimits
from phasewalk.model.outputs import OUTPUT_NAMES
from phasewalk.recording import style
from phasewalk.sim.result import SimResult

__all__ = ["INPUT_NAMES", "JOINT_NAMES", "SeriesGroup", "contact_use", "log_series"]

INPUT_NAMES = ("left_hip_roll", "left_hip_pitch", "left_knee", "right_hip_roll",
               "right_hip_pitch", "right_knee", "ankle_x", "ankle_y", "ankle_z")
"""Names of the nine inputs τ of Eq. 20 (hip and knee torques, then the stance-ankle torques)."""

JOINT_NAMES = INPUT_NAMES[:6]
"""The six leg joints, q[6:12]."""


@dataclass(frozen=True, slots=True)
class SeriesGroup:
    """One time-series view.

    Attributes:
        key: Entity folder under ``series/``.
        title: View title, with the unit.
        range: Y range of the view (from the first touchdown on), or None for automatic.
        start: Where the view's time range starts [s] (None: the whole run).
    """

    key: str
    title: str
    range: tuple[float, float] | None
    start: float | None


def _pretty(name: str) -> str:
    return name.replace("_", " ")


def contact_use(limits: ContactLimits, tau_ankle: np.ndarray, force: np.ndarray
                ) -> np.ndarray:
    """Friction, CoP x, CoP y and yaw use per tick (module docstring), (T, 4) [-]."""
    out = np.full((len(force), 4), np.nan)
    for i, (tau, f) in enumerate(zip(tau_ankle, force, strict=True)):
        fz = float(f[2])
        if fz <= 1e-9:
            continue
        lo, hi = limits.yaw_bounds(tau, f)
        half = (hi - lo) / 2
        out[i] = (np.hypot(f[0], f[1]) / (limits.friction * fz),
                  abs(tau[1]) / (fz * limits.half_length),
                  abs(tau[0]) / (fz * limits.half_width),
                  abs(tau[2] - (hi + lo) / 2) / half if half > 1e-9 else np.nan)
    return out


def _range(values: np.ndarray, t: np.ndarray, since: float, floor: float,
           include: tuple[float, ...] = ()) -> tuple[float, float]:
    """Y range of the finite values at t ≥ since, padded by 8 %, at least ``floor`` wide."""
    v = values[t >= since] if np.any(t >= since) else values
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (-floor / 2, floor / 2)
    lo = min((float(v.min()), *include))
    hi = max((float(v.max()), *include))
    mid, half = (lo + hi) / 2, max((hi - lo) / 2 * 1.08, floor / 2)
    return (mid - half, mid + half)


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")


def _log_lines(rec: rr.RecordingStream, key: str, times: rr.TimeColumn,
               columns: dict[str, np.ndarray], unit: str, width: float = 1.5,
               first_colour: int = 0) -> None:
    for i, (name, values) in enumerate(columns.items(), start=first_colour):
        entity = f"series/{key}/{_slug(name)}"
        rr.send_columns(entity, indexes=[times],
                        columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)),
                        recording=rec)
        label = f"{_pretty(name)} [{unit}]" if unit else _pretty(name)
        rec.log(entity, rr.SeriesLines(names=[label], colors=[style.SERIES[i % 10]],
                                       widths=[width]), static=True)


def _log_limit(rec: rr.RecordingStream, key: str, t: np.ndarray, levels: dict[str, float]
               ) -> None:
    ends = rr.TimeColumn("sim_time", duration=[t[0], t[-1]])
    for name, level in levels.items():
        entity = f"series/{key}/{_slug(name)}"
        rr.send_columns(entity, indexes=[ends],
                        columns=rr.Scalars.columns(scalars=[level, level]), recording=rec)
        rec.log(entity, rr.SeriesLines(names=[_pretty(name)], colors=[style.AXIS],
                                       widths=[1.0]), static=True)


_KNOWN = frozenset({"t", "step", "stance", "q", "v", "y", "dy", "p_ref", "tau", "force",
                    "margins", "solve_time", "bundle", "active", "residual", "command_margins"})
"""SimResult arrays logged above; any other per-tick numeric array gets a view of its own."""


def _log_extras(rec: rr.RecordingStream, r: SimResult, times: rr.TimeColumn, t1: float
                ) -> list[SeriesGroup]:
    """One view per per-tick numeric SimResult array not logged otherwise, by field name."""
    groups = []
    t = np.asarray(r.t, dtype=float)
    for f in dataclasses.fields(r):
        value = getattr(r, f.name)
        if f.name in _KNOWN or not isinstance(value, np.ndarray) or value.dtype.kind not in "fiu":
            continue
        if value.ndim not in (1, 2) or len(value) != len(t) or len(t) == 0:
            continue
        data = value.astype(float).reshape(len(t), -1)
        key = f"extra_{f.name}"
        _log_lines(rec, key, times, {f"{f.name}_{j}" if data.shape[1] > 1 else f.name: col
                                     for j, col in enumerate(data.T)}, "")
        groups.append(SeriesGroup(key, f"{f.name} (SimResult.{f.name})",
                                  _range(data.ravel(), np.repeat(t, data.shape[1]), t1 + 1e-9,
                                         1e-9), t1))
    return groups


def log_series(rec: rr.RecordingStream, result: SimResult, limits: ContactLimits,
               joint_lower: np.ndarray, joint_upper: np.ndarray, weight: float,
               use: np.ndarray | None = None) -> list[SeriesGroup]:
    """Log every time series (module docstring); returns the views to show them in.

    Args:
        rec: The recording.
        result: The run.
        limits: The stance sole's contact limits.
        joint_lower: Lower limits of the six leg joints [rad].
        joint_upper: Their upper limits [rad].
        weight: m g [N].
        use: :func:`contact_use` per tick, if already computed.
    """
    r = result
    t = np.asarray(r.t, dtype=float)
    if len(t) == 0:
        return []
    times = rr.TimeColumn("sim_time", duration=t)
    landings = [e.time for e in r.events if e.kind.value == "touchdown"]
    t1 = landings[0] if landings else float(t[0])
    since = t1 + 1e-9
    groups: list[SeriesGroup] = []

    def add(key: str, title: str, data: np.ndarray, floor: float,
            include: tuple[float, ...] = ()) -> None:
        groups.append(SeriesGroup(key, title, _range(data.ravel(), np.repeat(t, data.size
                                                                              // len(t)),
                                                     since, floor, include), t1))

    pos = 1e3 * r.y[:, [0, 1, 2, 6, 7, 8]]
    names = [OUTPUT_NAMES[i] for i in (0, 1, 2, 6, 7, 8)]
    _log_lines(rec, "position", times, dict(zip(names, pos.T, strict=True)), "mm")
    add("position", "tracking errors: hip and swing ankle [mm]", pos, 2.0)
    trunk = 1e3 * r.y[:, 3:6]
    _log_lines(rec, "trunk", times, dict(zip(OUTPUT_NAMES[3:6], trunk.T, strict=True)), "mrad")
    add("trunk", "tracking errors: trunk [mrad]", trunk, 2.0)
    _log_lines(rec, "joint_torque", times, dict(zip(JOINT_NAMES, r.tau[:, :6].T, strict=True)),
               "N·m")
    add("joint_torque", "hip and knee torques [N·m]", r.tau[:, :6], 10.0)
    _log_lines(rec, "ankle_torque", times, dict(zip(INPUT_NAMES[6:], r.tau[:, 6:].T,
                                                    strict=True)), "N·m")
    add("ankle_torque", "stance-ankle torques [N·m]", r.tau[:, 6:], 5.0)
    _log_lines(rec, "force", times, {f"f_{c}": r.force[:, i] for i, c in enumerate("xyz")}, "N")
    _log_limit(rec, "force", t, {"weight m g [N]": weight})
    add("force", "contact force [N]", r.force, 10.0, (0.0, weight))
    use = contact_use(limits, r.tau[:, 6:9], r.force) if use is None else use
    _log_lines(rec, "contact_use", times, dict(zip(("friction", "cop_x", "cop_y", "yaw"),
                                                   use.T, strict=True)), "")
    commanded = np.asarray(getattr(r, "command_margins", np.zeros((0, 5))))
    if len(commanded) == len(t):
        # What the controller asked of the sole (SimResult.command_margins): above 1 where
        # it commands a CoP the true sole cannot produce.
        cmd = np.column_stack([1 - commanded[:, 2] / limits.half_length,
                               1 - commanded[:, 3] / limits.half_width])
        _log_lines(rec, "contact_use/commanded", times,
                   {"commanded cop_x": cmd[:, 0], "commanded cop_y": cmd[:, 1]}, "", 1.0, 4)
        use = np.column_stack([use, cmd])
    _log_limit(rec, "contact_use", t, {"limit": 1.0})
    add("contact_use", "contact limits used [fraction; 1 = the sole's limit]",
        np.clip(use, 0, 3), 0.2, (0.0, 1.0))
    q = r.q[:, 6:12]
    mid, half = (joint_upper + joint_lower) / 2, (joint_upper - joint_lower) / 2
    rng = (q - mid) / half
    _log_lines(rec, "joint_range", times, dict(zip(JOINT_NAMES, rng.T, strict=True)), "")
    _log_limit(rec, "joint_range", t, {"lower limit": -1.0, "upper limit": 1.0})
    groups.append(SeriesGroup("joint_range", "leg joints in their range [−1 lower limit, +1 "
                                             "upper limit]", (-1.1, 1.1), None))
    _log_lines(rec, "tick", times, {"controller tick": 1e3 * r.solve_time}, "ms")
    add("tick", "controller time per tick [ms]", 1e3 * np.asarray(r.solve_time), 0.1)
    if len(r.residual) == len(t):
        _log_lines(rec, "residual", times, {"QP tracking residual": r.residual}, "m/s²")
        add("residual", "QP tracking residual [m/s², rad/s²]", np.asarray(r.residual), 1e-3)
    groups += _log_extras(rec, r, times, t1)
    _log_lines(rec, "bundle", times, {"region (0 B, 1 R, 2 outside)": r.bundle.astype(float)},
               "")
    groups.append(SeriesGroup("bundle", "CoM region: 0 in B(ε), 1 in R, 2 outside",
                              (-0.2, 2.2), None))
    return groups
