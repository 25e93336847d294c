"""The rerun recording of a walk (recording/) reads back with the expected content and renders."""

from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from phasewalk.control.contact_limits import ContactLimits
from phasewalk.exceptions import PhasewalkError
from phasewalk.problem import Stance, load_problem
from phasewalk.recording import OUTPUT_NAMES, record_walk
from phasewalk.recording import style
from phasewalk.recording.events import event_lines
from phasewalk.recording.phase import ASPECT, PlotBox, portraits
from phasewalk.recording.scene import terrain_blocks
from phasewalk.recording.headless_viewer import ScreenshotError, screenshot
from phasewalk.recording.series import contact_use
from phasewalk.sim.result import EventKind
from phasewalk.sim.walk import run_walk

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.fixture(scope="module")
def short_walk():
    """The first 0.8 s of the flat walk (one touchdown; Section 7 errors, assumed foot)."""
    return run_walk(load_problem(PROBLEMS / "flat_terrain.toml"), duration=0.8)


@pytest.fixture(scope="module")
def recording(short_walk, tmp_path_factory) -> Path:
    """The short walk's recording."""
    return record_walk(short_walk, tmp_path_factory.mktemp("rec") / "walk.rrd")


@pytest.fixture(scope="module")
def store(recording: Path):
    """The recording read back."""
    return rr.chunk.RrdReader(str(recording)).store()


def _summary(store) -> dict[str, list[str]]:
    rows: dict[str, list[str]] = {}
    for line in store.summary().splitlines():
        entity, _, rest = line.partition(" ")
        rows.setdefault(entity, []).append(rest)
    return rows


def _column(store, entity: str, component: str) -> tuple[np.ndarray, list]:
    """(sim_time [s], values) of a component of a temporal entity, in time order."""
    times, values = [], []
    for chunk in store.stream():
        if str(chunk.entity_path) != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        if component not in batch.schema.names:
            continue
        times += list(np.asarray(batch.column("sim_time").cast("int64")) / 1e9)
        values += batch.column(component).to_pylist()
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], [values[i] for i in order]


def test_recording_holds_one_row_per_tick_and_a_static_scene(short_walk, store,
                                                             recording: Path) -> None:
    """Series, robot poses, trails and markers have one row per tick; the scene is static."""
    rows = _summary(store)
    ticks = len(short_walk.result.t)
    temporal = ([f"/series/position/{n}" for n in ("hip_x", "hip_y", "hip_z", "swing_x",
                                                   "swing_y", "swing_z")]
                + [f"/series/trunk/{n}" for n in OUTPUT_NAMES[3:6]]
                + [f"/series/joint_torque/{n}" for n in ("left_hip_roll", "right_knee")]
                + ["/series/contact_use/cop_x", "/series/tick/controller_tick",
                   "/world/robot/trunk", "/world/robot/left_thigh", "/world/robot/right_shank",
                   "/world/robot/left_sole", "/world/robot/right_sole", "/world/contact/cop",
                   "/world/contact/force", "/world/com/now", "/phase/sagittal/plot/now"])
    for entity in temporal:
        assert any(f"rows={ticks} " in r and "sim_time" in r for r in rows[entity]), entity
    for entity in ("/world/com/actual", "/phase/sagittal/plot/actual",
                   "/phase/lateral/plot/actual"):  # one segment per pair of ticks
        assert any(f"rows={ticks - 1} " in r for r in rows[entity]), entity
    for entity in ("/world/terrain", "/world/footholds/planned", "/world/com/nominal",
                   "/phase/sagittal/plot/nominal", "/phase/sagittal/plot/invariant",
                   "/phase/sagittal/plot/recoverable", "/phase/lateral/plot/invariant",
                   "/summary"):
        assert any("static=True" in r for r in rows[entity]), entity
    assert "/events" in rows and not list(recording.parent.glob(".*.tmp"))


def _static(store, entity: str, component: str) -> list:
    """The value of a static component."""
    for chunk in store.stream():
        if str(chunk.entity_path) == entity and chunk.is_static:
            batch = chunk.to_record_batch()
            if component in batch.schema.names:
                return batch.column(component).to_pylist()[0]
    raise KeyError(f"{entity} {component}")


def _rotation(xyzw) -> np.ndarray:
    x, y, z, w = np.asarray(xyzw, dtype=float)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_logged_shank_cylinder_ends_at_the_sole_and_the_stance_sole_is_on_its_foothold(
        short_walk, store) -> None:
    """The shank cylinder as logged (pose × shape) ends at the logged sole, 0.35 m from the
    knee; the stance sole stays on its planned foothold (Assumption 2)."""
    shape = next(e for e in _summary(store) if e.startswith("/world/robot/left_shank/shape"))
    center = np.asarray(_static(store, shape, "Cylinders3D:centers")[0])
    length = float(_static(store, shape, "Cylinders3D:lengths")[0])
    local = _rotation(_static(store, shape, "Cylinders3D:quaternions")[0])
    t, trans = _column(store, "/world/robot/left_shank", "Transform3D:translation")
    _, quat = _column(store, "/world/robot/left_shank", "Transform3D:quaternion")
    _, sole = _column(store, "/world/robot/left_sole", "Transform3D:translation")
    assert length == pytest.approx(0.35)
    for i in (0, len(t) // 2, len(t) - 1):
        rot = _rotation(quat[i][0])
        ends = [np.asarray(trans[i][0]) + rot @ (center + local @ [0, 0, s * length / 2])
                for s in (1, -1)]
        assert np.linalg.norm(ends[0] - np.asarray(trans[i][0])) < 1e-5  # the knee
        assert np.linalg.norm(ends[1] - np.asarray(sole[i][0])) < 1e-5  # the ankle
    r = short_walk.result
    left_stance = np.flatnonzero(np.asarray(r.stance) == 0)
    foothold = np.asarray(short_walk.plan.steps[0].foot)
    assert short_walk.plan.steps[0].stance is Stance.LEFT
    soles = np.array([sole[i][0] for i in left_stance])
    assert np.max(np.abs(soles - foothold)) < 5e-3


def test_centre_of_pressure_matches_the_simulators_margins(short_walk, store) -> None:
    """The drawn CoP d = CoP − ankle has |d| = L/2 − margin_copx, W/2 − margin_copy of the
    simulator, and d × f gives the ankle torques' x and y (the moment about the ankle)."""
    r = short_walk.result
    foot = short_walk.biped.foot
    t, cop = _column(store, "/world/contact/cop", "Transform3D:translation")
    _, left = _column(store, "/world/robot/left_sole", "Transform3D:translation")
    _, right = _column(store, "/world/robot/right_sole", "Transform3D:translation")
    ok = np.flatnonzero(r.force[:, 2] > 1.0)
    for i in ok[:: max(1, len(ok) // 50)]:
        ankle = np.asarray((left if r.stance[i] == 0 else right)[i][0])
        d = np.asarray(cop[i][0]) - ankle
        assert abs(abs(d[0]) - (foot.length / 2 - r.margins[i, 2])) < 1e-5
        assert abs(abs(d[1]) - (foot.width / 2 - r.margins[i, 3])) < 1e-5
        moment = np.cross([d[0], d[1], 0.0], r.force[i])
        np.testing.assert_allclose(moment[:2], r.tau[i, 6:8], atol=1e-5 * r.force[i, 2] + 1e-4)
        assert d[2] > 0.0  # drawn on the sole's top face


def test_contact_use_is_one_minus_the_margin_over_the_limit(short_walk) -> None:
    """Friction, CoP and yaw use agree with the simulator's margins (1 − margin / limit)."""
    r = short_walk.result
    limits = ContactLimits.from_foot(short_walk.biped.foot, short_walk.problem.control.friction)
    use = contact_use(limits, r.tau[:, 6:9], r.force)
    fz = r.force[:, 2]
    ok = fz > 1.0
    np.testing.assert_allclose(use[ok, 0], 1 - r.margins[ok, 0] / (limits.friction * fz[ok]),
                               rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(use[ok, 1], 1 - r.margins[ok, 2] / limits.half_length,
                               atol=1e-9)
    np.testing.assert_allclose(use[ok, 2], 1 - r.margins[ok, 3] / limits.half_width, atol=1e-9)
    half = np.array([np.subtract(*limits.yaw_bounds(tau, f)[::-1]) / 2
                     for tau, f in zip(r.tau[ok, 6:9], r.force[ok], strict=True)])
    room = half > 1e-9  # else the cone leaves no yaw interval: use undefined (NaN)
    assert room.sum() > 100 and np.all(np.isnan(use[ok, 3][~room]))
    np.testing.assert_allclose(use[ok, 3][room], 1 - r.margins[ok, 4][room] / half[room],
                               atol=1e-9)


def test_contact_violations_are_one_line_per_step_with_fractions(short_walk) -> None:
    """Ten violation onsets in two steps become two lines in units of the sole's limit."""
    r = short_walk.result
    onsets = r.events_of(EventKind.CONTACT_VIOLATION)
    limits = ContactLimits.from_foot(short_walk.biped.foot, short_walk.problem.control.friction)
    lines = [s for _, s, _ in event_lines(r, contact_use(limits, r.tau[:, 6:9], r.force))
             if "contact limits" in s]
    assert len(onsets) >= 5 and len(lines) == len({e.step for e in onsets})
    assert all("×" in s and "margin" not in s for s in lines)


def test_series_scale_is_set_after_the_first_touchdown(short_walk) -> None:
    """The position view's range covers the errors after T_1 but not the initial 0.2 m."""
    import rerun as rr_

    from phasewalk.recording.series import log_series

    r = short_walk.result
    rec = rr_.RecordingStream("test")
    rec.memory_recording()
    limits = ContactLimits.from_foot(short_walk.biped.foot)
    groups = {g.key: g for g in log_series(rec, r, limits, short_walk.biped.joint_lower,
                                           short_walk.biped.joint_upper, 373.0)}
    t1 = r.events_of(EventKind.TOUCHDOWN)[0].time
    mm = 1e3 * r.y[:, [0, 1, 2, 6, 7, 8]]
    lo, hi = groups["position"].range
    after = mm[r.t > t1]
    assert lo <= after.min() and hi >= after.max()
    assert max(abs(lo), abs(hi)) < np.abs(mm).max() / 3
    assert groups["position"].start == pytest.approx(t1)


def test_phase_plot_points_velocity_up_at_a_readable_aspect() -> None:
    """The plot transform maps the data box to [0, ASPECT] × [−1, 0], higher velocity higher."""
    box = PlotBox((0.0, 2.0), (0.3, 0.9))
    tf = box.transform()
    scale = np.asarray(tf.scale.as_arrow_array().to_pylist()[0]) if hasattr(
        tf.scale, "as_arrow_array") else None
    trans = np.asarray(tf.translation.as_arrow_array().to_pylist()[0])
    scale = np.asarray(tf.scale.as_arrow_array().to_pylist()[0]) if scale is None else scale

    def screen(x: float, v: float) -> np.ndarray:
        return scale[:2] * [x, v] + trans[:2]

    np.testing.assert_allclose(screen(0.0, 0.3), [0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(screen(2.0, 0.9), [ASPECT, -1.0], atol=1e-6)
    assert screen(1.0, 0.8)[1] < screen(1.0, 0.4)[1]  # rerun's y points down


def test_bundle_boundaries_are_the_orbital_energy_band(short_walk) -> None:
    """B(ε) curves satisfy ẋ_b² = ẋ_nom² ± ε at the nominal x (Eq. 7 with σ = ±ε)."""
    eps = short_walk.problem.robustness.epsilon
    sag, _, _ = portraits(short_walk.plan, short_walk.problem.robustness)
    nominal, lower, upper = sag.nominal[0], sag.invariant[0], sag.invariant[1]
    np.testing.assert_allclose(upper[:, 1] ** 2 - nominal[:, 1] ** 2, eps, rtol=1e-9)
    np.testing.assert_allclose(nominal[:, 1] ** 2 - lower[:, 1] ** 2, eps, rtol=1e-9)


def test_terrain_is_continuous_under_every_foothold(short_walk) -> None:
    """Ground blocks touch end to end and each foothold stands on a block at its height."""
    feet = np.array([s.foot for s in short_walk.plan.steps] + [short_walk.plan.next_foot])
    mins, maxs = terrain_blocks(feet)
    np.testing.assert_allclose(mins[1:, 0], maxs[:-1, 0])
    for p in feet:
        k = int(np.flatnonzero((mins[:, 0] <= p[0]) & (p[0] < maxs[:, 0]))[0])
        assert maxs[k, 2] == pytest.approx(p[2])


def test_unwritable_recording_path_is_a_clear_error(short_walk, tmp_path: Path) -> None:
    """A path under a file gives a PhasewalkError naming it and leaves nothing behind."""
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(PhasewalkError, match="cannot be written"):
        record_walk(short_walk, blocker / "walk.rrd")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def _screenshot(rrd: Path, png: Path) -> None:
    """Render the recording's default view headless, or skip saying why it cannot."""
    try:
        screenshot(rrd, png)
    except ScreenshotError as e:
        pytest.skip(str(e))


def _hue_pixels(hsv: np.ndarray, colour: tuple[int, int, int], tol: float = 12.0) -> int:
    """Saturated pixels within ``tol`` degrees of the colour's hue (any shading)."""
    want = 360.0 * colorsys.rgb_to_hsv(*(c / 255 for c in colour))[0]
    hue = hsv[..., 0].astype(float) * 360.0 / 255.0
    near = np.abs((hue - want + 180.0) % 360.0 - 180.0) < tol
    return int(np.sum(near & (hsv[..., 1] > 120) & (hsv[..., 2] > 60)))


def test_headless_screenshot_shows_both_legs_and_the_phase_curves(recording: Path,
                                                                  tmp_path: Path) -> None:
    """The rendered default view shows the robot's blue left and orange right leg in the 3D
    pane, and the B(ε) cyan and measured yellow in the portraits' pane."""
    pil = pytest.importorskip("PIL.Image")
    png = tmp_path / "shot.png"
    _screenshot(recording, png)
    hsv = np.asarray(pil.open(png).convert("HSV"))
    h, w, _ = hsv.shape
    walk = hsv[: int(0.75 * h), : int(0.45 * w)]  # the 3D view
    phase = hsv[:, int(0.45 * w): int(0.73 * w)]  # the two portraits
    # Measured at 3200 × 1800: ~19,300 pixels of each leg hue; ~10,200 (blue) and ~8,000
    # (orange) remain when the legs are drawn in the trunk's grey (soles, trails, outlines).
    scale = h * w / (3200 * 1800)
    assert _hue_pixels(walk, style.LEFT) > 14_500 * scale
    assert _hue_pixels(walk, style.RIGHT) > 14_500 * scale
    assert _hue_pixels(phase, style.INVARIANT) > 2_000 * scale
    assert _hue_pixels(phase, style.ACTUAL, 6.0) > 2_000 * scale


@pytest.mark.slow
def test_push_recovery_recording_stays_under_10_mb(tmp_path: Path) -> None:
    """The whole Section 7.3 walk, every tick posed, records to at most 10 MB (5.8 MB measured)."""
    walk = run_walk(load_problem(PROBLEMS / "push_recovery.toml"))
    path = record_walk(walk, tmp_path / "push.rrd")
    assert path.stat().st_size <= 10e6
    rows = _summary(rr.chunk.RrdReader(str(path)).store())
    assert "/world/push/1" in rows and "/world/footholds/replanned_1" in rows


def test_robot_every_thins_the_poses_only(short_walk, tmp_path: Path) -> None:
    """robot_every = 10 poses the links every 10th tick; series keep one row per tick."""
    rows = _summary(rr.chunk.RrdReader(str(record_walk(short_walk, tmp_path / "w.rrd",
                                                       robot_every=10))).store())
    ticks = len(short_walk.result.t)
    assert any(f"rows={(ticks + 9) // 10} " in r for r in rows["/world/robot/left_thigh"])
    assert any(f"rows={ticks} " in r for r in rows["/series/position/hip_x"])


def test_summary_document_lists_every_scalar_field(short_walk) -> None:
    """Every scalar Summary field, and those of a nested dataclass, get a row by name."""
    import dataclasses

    from phasewalk.recording.writer import summary_markdown
    from phasewalk.sim.summary import summarize

    summary = summarize(short_walk)
    md = summary_markdown(summary)
    scalars = [f.name for f in dataclasses.fields(summary)
               if isinstance(getattr(summary, f.name), (int, float, str, tuple))
               and f.name != "landings"]
    assert all(f"| {name} |" in md for name in scalars) and "steps taken" in md

    @dataclasses.dataclass
    class Report:
        margin: float

    @dataclasses.dataclass
    class Extended:
        report: Report
        p99: float

    md = summary_markdown(Extended(Report(0.25), 1.5e-4))
    assert "| report.margin | 0.25 |" in md and "| p99 | 0.00015 |" in md


def test_events_table_lists_event_numbers_but_not_violation_onsets(short_walk) -> None:
    """The summary's event table has the touchdown with its timing error, no onsets."""
    from phasewalk.recording.writer import events_markdown

    md = events_markdown(short_walk.result)
    touchdown = short_walk.result.events_of(EventKind.TOUCHDOWN)[0]
    assert f"| {touchdown.time:.4f} | touchdown | 1 |" in md and "time_error" in md
    assert "contact_violation" not in md


def test_bad_urdf_visuals_are_clear_errors(tmp_path: Path) -> None:
    """A visual with an unknown shape or a malformed origin is a ModelError naming it."""
    from phasewalk.exceptions import ModelError
    from phasewalk.recording.robot import urdf_visuals

    bad_shape = tmp_path / "shape.urdf"
    bad_shape.write_text('<robot name="r"><link name="a"><visual><geometry><capsule '
                         'radius="1" length="1"/></geometry></visual></link></robot>')
    with pytest.raises(ModelError, match="link 'a' visual 0: geometry 'capsule'"):
        urdf_visuals(bad_shape)
    bad_origin = tmp_path / "origin.urdf"
    bad_origin.write_text('<robot name="r"><link name="b"><visual><origin xyz="0 0"/>'
                          '<geometry><box size="1 1 1"/></geometry></visual></link></robot>')
    with pytest.raises(ModelError, match="'0 0' has 2 numbers, expected 3"):
        urdf_visuals(bad_origin)
    with pytest.raises(ModelError, match="cannot be read"):
        urdf_visuals(tmp_path / "missing.urdf")


def test_screenshot_without_xvfb_names_what_is_missing(recording: Path, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """With no xvfb-run on PATH the error says to install xvfb."""
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(ScreenshotError, match="xvfb-run not found: install xvfb"):
        screenshot(recording, tmp_path / "x.png")


def test_other_per_tick_result_arrays_get_a_view_by_name(short_walk) -> None:
    """A per-tick numeric SimResult array the recording does not know gets its own view."""
    import dataclasses

    from phasewalk.recording.series import log_series
    from phasewalk.sim.result import SimResult

    @dataclasses.dataclass(frozen=True, slots=True)
    class Extended(SimResult):
        cop_excess: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 2)))

    r = short_walk.result
    excess = np.column_stack([np.linspace(0, 3, len(r.t)), np.linspace(0, -1, len(r.t))])
    ext = Extended(**{f.name: getattr(r, f.name) for f in dataclasses.fields(r)},
                   cop_excess=excess)
    rec = rr.RecordingStream("test")
    rec.memory_recording()
    limits = ContactLimits.from_foot(short_walk.biped.foot)
    groups = {g.key: g for g in log_series(rec, ext, limits, short_walk.biped.joint_lower,
                                           short_walk.biped.joint_upper, 373.0)}
    lo, hi = groups["extra_cop_excess"].range
    after = excess[r.t > groups["extra_cop_excess"].start]
    assert lo <= after.min() and hi >= after.max()
    assert "SimResult.cop_excess" in groups["extra_cop_excess"].title
