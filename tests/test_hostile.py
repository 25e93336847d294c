"""Hostile input: malformed problem files give one clear line, exit status 2, no traceback."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from phasewalk.cli import main
from phasewalk.problem import _toml_text

ROOT = Path(__file__).resolve().parents[1]
BASE: dict[str, Any] = tomllib.loads((ROOT / "problems" / "flat_terrain.toml").read_text())


def _parent(d: dict, path: str) -> tuple[Any, str]:
    """The container of a dotted path (``steps[2].apex_velocity``) and its last key."""
    *head, last = path.split(".")
    node: Any = d
    for part in head:
        if "[" in part:
            name, idx = part[:-1].split("[")
            node = node[name][int(idx)]
        else:
            node = node.setdefault(part, {})
    return node, last


def _set(path: str, value: Any) -> Callable[[dict], None]:
    """A mutation that sets a dotted path to a value."""

    def apply(d: dict) -> None:
        node, last = _parent(d, path)
        node[last] = value

    return apply


def _drop(path: str) -> Callable[[dict], None]:
    """A mutation that deletes a dotted path."""

    def apply(d: dict) -> None:
        node, last = _parent(d, path)
        del node[last]

    return apply


def _steps(fn: Callable[[list], Any]) -> Callable[[dict], None]:
    def apply(d: dict) -> None:
        d["steps"] = fn(d["steps"])

    return apply


# (case id, mutation of the base problem, substring the one-line message must contain)
CASES: list[tuple[str, Callable[[dict], None], str]] = [
    ("no-steps-section", _drop("steps"), "steps"),
    ("one-step", _steps(lambda s: s[:1]), "steps"),
    ("steps-not-a-list", _set("steps", 3), "steps"),
    ("steps-not-tables", _set("steps", [0.0, 0.3, 0.6]), "steps[k=1]"),
    ("step-missing-foot", _drop("steps[1].foot_x"), "steps[k=2].foot_x"),
    ("foot-x-with-unit", _set("steps[2].foot_x", "0.6 m"), "steps[k=3].foot_x"),
    ("foot-x-bool", _set("steps[2].foot_x", True), "steps[k=3].foot_x"),
    ("foot-x-huge", _set("steps[7].foot_x", 1e300), "steps[k=8].foot_x"),
    ("apex-zero", _set("steps[3].apex_velocity", 0.0), "steps[k=4].apex_velocity"),
    ("apex-negative", _set("steps[3].apex_velocity", -0.2), "steps[k=4].apex_velocity"),
    ("apex-nan", _set("steps[3].apex_velocity", math.nan), "steps[k=4].apex_velocity"),
    ("apex-inf", _set("steps[3].apex_velocity", math.inf), "steps[k=4].apex_velocity"),
    ("apex-huge", _set("steps[3].apex_velocity", 1e9), "steps[k=4].apex_velocity"),
    ("com-height-negative", _set("steps[1].com_height", -0.6), "steps[k=2].com_height"),
    ("com-height-zero", _set("steps[1].com_height", 0.0), "steps[k=2].com_height"),
    ("terrain-huge", _set("steps[4].terrain_height", 1e6), "steps[k=5].terrain_height"),
    ("surface-below-foot", _set("steps[0].surface", [0.0, 0.0, -0.5]), "step"),
    ("surface-wrong-length", _set("steps[0].surface", [0.0, 0.6]), "steps[k=1].surface"),
    ("footholds-decrease", _set("steps[4].foot_x", 0.1), "steps[k=5].foot_x"),
    ("footholds-repeat", _set("steps[4].foot_x", 0.9), "steps[k=5].foot_x"),
    ("unknown-top-key", _set("stpes", 1), "did you mean 'steps'"),
    ("unknown-step-key", _set("steps[0].apex_velocty", 0.4), "did you mean 'apex_velocity'"),
    ("unknown-section-key", _set("planner.stepwidth", 0.2), "did you mean 'step_width'"),
    ("section-not-a-table", _set("planner", 5), "planner"),
    ("gravity-negative", _set("planner.gravity", -9.81), "planner.gravity"),
    ("mass-negative", _set("planner.mass", -38.0), "planner.mass"),
    ("mass-zero", _set("planner.mass", 0.0), "planner.mass"),
    ("step-width-zero", _set("planner.step_width", 0.0), "planner.step_width"),
    ("first-stance-bad", _set("planner.first_stance", "middle"), "planner.first_stance"),
    ("initial-x-ahead", _set("planner.initial_x", 0.5), "planner.initial_x"),
    ("kp-negative", _set("control.kp", -400.0), "control.kp"),
    ("kd-string", _set("control.kd", "fast"), "control.kd"),
    ("contact-model-bad", _set("control.contact_model", "magic"), "control.contact_model"),
    ("friction-negative", _set("control.friction", -1.0), "control.friction"),
    ("initial-error-length", _set("initial_error.position", [0.1, 0.2]),
     "initial_error.position"),
    ("initial-error-nan", _set("initial_error.velocity", [0.0, math.nan, 0.0]),
     "initial_error.velocity[1]"),
    ("initial-error-huge", _set("initial_error.position", [0.0, 0.0, 50.0]),
     "initial_error.position[2]"),
    ("push-both-triggers", _set("push", {"delta_velocity": [0.2, 0, 0], "at_x": 0.7,
                                         "at_time": 1.0}), "push"),
    ("push-no-trigger", _set("push", {"delta_velocity": [0.2, 0.0, 0.0]}), "push"),
    ("push-length", _set("push", {"delta_velocity": [0.2, 0.0], "at_x": 0.7}),
     "push.delta_velocity"),
    ("sim-step-zero", _set("simulation.sim_step", 0.0), "simulation.sim_step"),
    ("sim-step-negative", _set("simulation.sim_step", -1e-3), "simulation.sim_step"),
    ("control-period-not-multiple", _set("simulation.control_period", 7e-4),
     "simulation.control_period"),
    ("clearance-negative", _set("trajectory.clearance", -0.05), "trajectory.clearance"),
    ("clearance-impossible", _set("trajectory.clearance", 0.9), "trajectory.clearance"),
    ("horizon-zero", _set("replanning.horizon", 0), "replanning.horizon"),
    ("horizon-float", _set("replanning.horizon", 2.5), "replanning.horizon"),
    ("strategy-bad", _set("replanning.strategy", "pray"), "replanning.strategy"),
    ("omega-bounds-inverted", _set("replanning.omega_min", 9.0), "replanning.omega_min"),
    ("epsilon-zero", _set("robustness.epsilon", 0.0), "robustness.epsilon"),
    ("disturbance-over-authority", _set("robustness.disturbance_max", 1e3),
     "robustness.disturbance_max"),
    ("urdf-missing", _set("robot.urdf", "no/such/robot.urdf"), "robot.urdf"),
    ("urdf-not-xml", _set("robot.urdf", "flat_terrain.toml"), "robot.urdf"),
]


def _write(tmp_path: Path, mutate: Callable[[dict], None]) -> Path:
    data = copy.deepcopy(BASE)
    mutate(data)
    path = tmp_path / "problems" / "hostile.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(_toml_text(data))
    (path.parent / "flat_terrain.toml").write_text("not xml at all")
    return path


def test_suite_is_large_enough():
    """The hostile suite has at least 40 distinct malformed problems."""
    assert len({c[0] for c in CASES}) == len(CASES) >= 40


@pytest.mark.parametrize(("case", "mutate", "expected"), CASES, ids=[c[0] for c in CASES])
def test_hostile_problem_gives_one_clear_line(case, mutate, expected, tmp_path, capsys):
    """The CLI exits 2 with one `phasewalk: error:` line naming the field, no traceback."""
    path = _write(tmp_path, mutate)
    before = set(tmp_path.rglob("*"))
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("phasewalk: error: ") and expected in lines[0], lines[0]
    assert "Traceback" not in err
    assert set(tmp_path.rglob("*")) == before, "output left behind"


@pytest.mark.parametrize("content", [b"\x00\x01\xff garbage", b"", b"[steps\nfoot_x = 1"],
                         ids=["binary", "empty", "broken-toml"])
def test_files_that_are_not_problems(content, tmp_path, capsys):
    """Binary, empty and syntactically broken files give one line and status 2."""
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    assert main(["plan", str(path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("phasewalk: error: ")


def test_directory_instead_of_file(tmp_path):
    """A directory as problem file is rejected by the installed command without a traceback."""
    proc = subprocess.run([sys.executable, "-m", "phasewalk.cli", "plan", str(tmp_path)],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


SIM_CASES: list[tuple[str, Callable[[dict], None], str]] = [
    ("foothold-out-of-reach", _set("steps[3].foot_x", 1.6), "step"),
    ("com-too-high-for-legs", _steps(lambda s: [{**x, "com_height": 0.9} for x in s]), "step"),
    ("swing-speed-below-touchdown", _set("trajectory.max_swing_velocity", 1e-4),
     "trajectory.min_touchdown_speed"),
]


@pytest.mark.parametrize(("case", "mutate", "expected"), SIM_CASES, ids=[c[0] for c in SIM_CASES])
def test_hostile_sim_problem_gives_one_clear_line(case, mutate, expected, tmp_path, capsys):
    """`phasewalk sim` on a physically impossible problem: one line, status 2, no recording."""
    path = _write(tmp_path, mutate)
    out = tmp_path / "runs" / "x.rrd"
    assert main(["sim", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("phasewalk: error: ") and expected in lines[0]
    assert "Traceback" not in err and not out.exists()
    assert not list((tmp_path / "runs").glob("*")) if (tmp_path / "runs").exists() else True


@pytest.mark.parametrize("out", ["/proc/no/such.rrd", "{tmp}/file/x.rrd", "{tmp}/x.txt"],
                         ids=["proc", "under-a-file", "not-rrd"])
def test_unwritable_recording_path(out, tmp_path, capsys):
    """An .rrd output path that cannot be written is refused before the run, status 2."""
    (tmp_path / "file").write_text("x")
    target = out.format(tmp=tmp_path)
    assert main(["sim", str(ROOT / "problems" / "flat_terrain.toml"), "--out", target]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("phasewalk: error: --out")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
