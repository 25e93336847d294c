"""Tests of the ``phasewalk`` command (cli.py)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from phasewalk.cli import main


def test_plan_prints_table(problems_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`phasewalk plan` prints what the keyframe optimization changed and why, then a header,
    a units row, one row per step with its (A2) residual, and the final landing; status 0."""
    assert main(["plan", str(problems_dir / "uneven_terrain.toml")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("uneven_terrain: 7 steps")
    assert out[1].startswith("keyframe optimization: Solve_Succeeded")
    assert any(line.startswith("  step 5: ż jumps by 0.188 m/s") for line in out)
    head = next(i for i, line in enumerate(out) if line.startswith(" k stance"))
    assert out[head].split()[-1] == "(A2)" and out[head + 1].split()[-1] == "[m/s]"
    rows = out[head + 2:]
    assert len(rows) == 7 + 1 and rows[-1].startswith("landing at ζ_7")
    for k, row in enumerate(rows[:-1], start=1):
        cells = row.split()
        assert int(cells[0]) == k and abs(float(cells[-3])) <= 0.05 + 5e-4  # Δż_sw [m/s]
        assert 0.0 <= float(cells[-1]) <= 0.06  # (A2) [m/s]


def test_plan_verbatim_key(tmp_path: Path, problems_dir: Path,
                           capsys: pytest.CaptureFixture[str]) -> None:
    """With planner.optimize_keyframes = false the plan says so and keeps the ż jumps."""
    text = (problems_dir / "uneven_terrain.toml").read_text().replace(
        "mass = 38.0\n", "mass = 38.0\noptimize_keyframes = false\n", 1)
    off = tmp_path / "verbatim.toml"
    off.write_text(text)
    assert main(["plan", str(off)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].startswith("keyframe optimization: off")
    head = next(i for i, line in enumerate(out) if line.startswith(" k stance"))
    jumps = [abs(float(r.split()[-3])) for r in out[head + 2:head + 9]]
    assert max(jumps) > 0.19


def test_missing_file_one_line_status_2(tmp_path: Path) -> None:
    """A missing file gives exit status 2 and one `phasewalk: error:` line, no traceback."""
    proc = subprocess.run([sys.executable, "-m", "phasewalk.cli", "plan",
                           str(tmp_path / "missing.toml")], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("phasewalk: error: problem file")


def test_bad_problem_one_line(tmp_path: Path, problems_dir: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    """A bad field gives status 2 and a single line naming the field."""
    text = (problems_dir / "flat_terrain.toml").read_text().replace(
        "apex_velocity = 0.4\n", "apex_velocity = -0.4\n", 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert main(["plan", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "steps[k=1].apex_velocity" in err[0]


def test_planning_error_one_line(tmp_path: Path, problems_dir: Path,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    """A PlanningError (curves that do not cross) gives status 2 and one line naming the step."""
    text = (problems_dir / "flat_terrain.toml").read_text().replace(
        "apex_velocity = 0.55\n", "apex_velocity = 2.5\n", 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert main(["plan", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("phasewalk: error: step 3")


def test_bench_quick_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`phasewalk bench --quick --json` prints the table and writes the rows as JSON."""
    target = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--json", str(target)]) == 0
    assert "Algorithm 1" in capsys.readouterr().out
    rows = json.loads(target.read_text())
    assert rows[0]["suite"] == "planner" and rows[0]["median_s"] > 0
    assert not list(tmp_path.glob(".bench.json.*"))


def test_plan_with_push_shows_replan(problems_dir: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    """`phasewalk plan` on the push problem shows the pushed state's bundle and the re-plan."""
    assert main(["plan", str(problems_dir / "push_recovery.toml")]) == 0
    out = capsys.readouterr().out.splitlines()
    push = next(line for line in out if line.startswith("push Δv"))
    assert "x = 0.7000 m" in push and "step 3" in push and ": outside" in push
    i = next(i for i, line in enumerate(out) if line.startswith("re-plan (keyframe, H = 1)"))
    assert "Solve_Succeeded" in out[i] and out[i + 2].split()[-1] == "[m/s]"
    assert out[i + 3].split()[0] == "3"
    assert out[-1].startswith("landing at ζ_7")


# --- issue 18: what a new user hit --------------------------------------------------------

ROOT = Path(__file__).resolve().parents[1]


def _no_nan(token: str) -> float:
    raise ValueError(f"non-strict JSON constant {token}")


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    """`phasewalk --version` prints the package version and exits 0."""
    import phasewalk

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"phasewalk {phasewalk.__version__}"


@pytest.mark.parametrize(("argv", "option"), [
    (["sweep", "push", "--quick", "--strategies", "foo"], "--strategies"),
    (["sweep", "push", "--quick", "--tol", "0.02", "--directions", "y"], "--directions, --tol"),
    (["sweep", "push", "--quick", "--phases", "3"], "--phases"),
    (["sweep", "terrain", "--quick", "--runs", "6"], "--runs"),
], ids=["strategies", "tol-directions", "phases", "runs"])
def test_quick_refuses_the_options_it_overrides(argv, option, tmp_path, monkeypatch, capsys):
    """--quick with an option it would override: status 2, the option named, nothing run."""
    monkeypatch.chdir(tmp_path)  # outside the repository: the default problem is still found
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--quick" in err[0] and option in err[0], err
    assert not list(tmp_path.iterdir())


def test_sweep_argument_errors_come_first_outside_the_repo(tmp_path, monkeypatch, capsys):
    """From another folder a bad option is reported as itself, not as a missing problem file."""
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "push", "--strategies", "off,sideways"]) == 2
    err = capsys.readouterr().err
    assert "--strategies 'off,sideways'" in err and "problem file" not in err
    assert main(["sweep", "terrain", "--workers", "0"]) == 2
    assert "--workers 0" in capsys.readouterr().err


def _terrain(tmp_path: Path, *extra: str) -> list[str]:
    return ["sweep", "terrain", "--workers", "1", "--out", str(tmp_path / "t.json"), *extra]


def test_terrain_sweep_json_is_strict_and_grows(tmp_path, monkeypatch, capsys):
    """A terrain sweep from another folder: strict JSON (no NaN), each run's drawn terrain and
    failure details stored; grown from 1 to 2 runs it keeps run 0 and adds run 1; other
    settings are refused naming the setting."""
    from phasewalk.problem import load_problem
    from phasewalk.robustness import TerrainConfig, random_problem

    monkeypatch.chdir(tmp_path)
    assert main(_terrain(tmp_path, "--runs", "1", "--duration", "0.3")) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("terrain sweep of uneven_terrain: 1 runs, 0 already in")
    text = (tmp_path / "t.json").read_text()
    data = json.loads(text, parse_constant=_no_nan)
    first = data["runs"]["run0000"]
    base = load_problem(ROOT / "problems" / "uneven_terrain.toml")
    drawn = random_problem(base, TerrainConfig(runs=1, seed=0), 0)
    assert first["inputs"]["terrain_height"] == [s.terrain_height for s in drawn.steps]
    assert first["inputs"]["apex_velocity"] == [s.apex_velocity for s in drawn.steps]
    assert first["inputs"]["terrain_height"][0] == 0.0
    if not first["survived"]:  # the failure names its step, as the message does
        assert first["failure_step"] is not None
        assert f"step {first['failure_step']}" in first["reason"]
    assert main(_terrain(tmp_path, "--runs", "2", "--duration", "0.3")) == 0
    out = capsys.readouterr().out
    assert "1 simulations" in out
    grown = json.loads((tmp_path / "t.json").read_text(), parse_constant=_no_nan)
    assert sorted(grown["runs"]) == ["run0000", "run0001"]
    assert grown["runs"]["run0000"] == first
    assert main(_terrain(tmp_path, "--runs", "2", "--duration", "0.3", "--seed", "1")) == 2
    err = capsys.readouterr().err
    assert "other settings (config.seed is 0 in the file, 1 now)" in err


def test_planning_failure_details_are_stored(tmp_path):
    """A run whose plan cannot be built is a record with the error's kind, its whole message
    (as the same run raises it directly) and the step it names."""
    from phasewalk.problem import load_problem, problem_to_dict
    from phasewalk.robustness.runs import RunSpec, run_one

    base = load_problem(ROOT / "problems" / "flat_terrain.toml")
    steps = list(base.steps)
    steps[3] = steps[3].__class__(foot_x=steps[3].foot_x, terrain_height=0.3,
                                  apex_velocity=steps[3].apex_velocity,
                                  com_height=steps[3].com_height)
    bad = base.replace(steps=tuple(steps))
    rec = run_one(RunSpec("x", problem_to_dict(bad), bad.base_dir, False, 0.2,
                          {"terrain_height": [s.terrain_height for s in bad.steps]}))
    from phasewalk.exceptions import PhasewalkError
    from phasewalk.sim.walk import run_walk

    with pytest.raises(PhasewalkError) as raised:  # the same run, directly
        run_walk(bad, replan_on=False, duration=0.2)
    message = " ".join(str(raised.value).split())
    assert not rec.survived and rec.reason.startswith("planning failed: ")
    assert rec.reason.endswith(message) and len(message) > 40
    assert rec.failure_step is not None and f"step {rec.failure_step}" in message
    assert rec.inputs["terrain_height"][3] == 0.3


def test_bench_checks_arguments_before_running(tmp_path, capsys):
    """--compare of a missing file and --json under /proc fail at once, before any suite."""
    assert main(["bench", "--compare", str(tmp_path / "missing.json")]) == 2
    err = capsys.readouterr().err
    assert "--compare" in err and "cannot be read" in err and "bench [1/" not in err
    assert main(["bench", "--json", "/proc/x.json"]) == 2
    err = capsys.readouterr().err
    assert "--json '/proc/x.json': cannot be written" in err and "bench [1/" not in err
    (tmp_path / "bad.json").write_text('{"not": "rows"}')
    assert main(["bench", "--compare", str(tmp_path / "bad.json")]) == 2
    assert "not a phasewalk bench JSON file" in capsys.readouterr().err
    assert main(["bench", "--only", "planer"]) == 2
    assert "planer is not a suite" in capsys.readouterr().err


def test_bench_check_exits_1_on_a_missed_target(monkeypatch, capsys):
    """A row that misses its target: reported, status 0; with --check, status 1."""
    import phasewalk.bench as bench
    from phasewalk.bench.core import Row, time_call

    def suite(quick: bool) -> list[Row]:
        slow = time_call(lambda: time.sleep(2e-3), repeats=3, warmup=0)
        fast = time_call(lambda: None, repeats=3)
        return [Row("sleep 2 ms", slow, target="< 1 ms", target_s=1e-3),
                Row("nothing", fast, target="< 1 s", target_s=1.0)]

    monkeypatch.setattr(bench, "SUITES", [("fake", suite)])
    assert main(["bench"]) == 0
    out = capsys.readouterr().out
    assert "target < 1 ms: MISSED" in out and "target < 1 s: met" in out
    assert "1 of 2 targets missed" in out and "fake: sleep 2 ms" in out
    assert main(["bench", "--check"]) == 1
    assert "1 of 2 targets missed" in capsys.readouterr().out


def test_bench_table_is_narrow_with_one_unit_spelling(capsys):
    """The model suite's table: <= 100 columns, times in µs (never 'us'), no repeated label,
    and each figure printed once with its baselines under it; progress on stderr first."""
    assert main(["bench", "--quick", "--only", "model"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert max(map(len, lines)) <= 100
    assert "µs" in captured.out and not re.search(r"\d us\b", captured.out)
    assert "model: model" not in captured.out and "model: M(q)" not in captured.out
    figures = [ln for ln in lines if ln.startswith("  M(q)")]
    assert len(figures) == len({*figures}) >= 1
    assert captured.err.splitlines()[0].startswith("bench [1/1]")


def _recording(path: Path) -> Path:
    import rerun as rr

    rec = rr.RecordingStream("phasewalk_test")
    rec.save(str(path))
    rec.log("p", rr.Points3D([[0.0, 0.0, 0.0]]))
    rec.flush()
    del rec
    return path


def test_view_refuses_a_non_recording(tmp_path, capsys):
    """A text file named .rrd is not a recording: status 2, one line saying so."""
    fake = tmp_path / "fake.rrd"
    fake.write_text("hello\n")
    assert main(["view", str(fake)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a rerun recording" in err[0]


def test_view_without_display_exits_1(tmp_path, monkeypatch, capsys):
    """A real recording but no display: no viewer opened, status 1, how to open it elsewhere."""
    path = _recording(tmp_path / "r.rrd")
    assert path.read_bytes()[:4] == b"RRF2"
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(path)]) == 1
    err = capsys.readouterr().err
    assert "no viewer opened" in err and "--web-viewer" in err


def test_minimal_problem_walks_with_default_com_height(tmp_path, monkeypatch, capsys):
    """A problem file with only footholds plans and walks (default CoM height 0.49 m is within
    the bundled robot's reach); on a terminal sim shows a live status from its start, and the
    summary says which way the real-time factor runs."""
    import phasewalk.cli as cli

    monkeypatch.setattr(cli, "_tty", lambda: True)
    path = tmp_path / "minimal.toml"
    path.write_text("[[steps]]\nfoot_x = 0.0\n[[steps]]\nfoot_x = 0.3\n[[steps]]\nfoot_x = 0.6\n")
    assert main(["sim", str(path), "--out", str(tmp_path / "m.rrd")]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("minimal: completed")
    assert re.search(r"real-time factor [\d.]+ \(simulated s per wall-clock s: "
                     r"(faster|slower) than real time\)", captured.out)
    states = captured.err.split("\r")
    assert states[0] == "" and states[1].startswith("sim minimal: planning")
    assert any(st.startswith("sim minimal: simulating, t =") for st in states)
    assert captured.err.endswith("\n")


def test_sim_error_on_a_terminal_erases_the_status_line(tmp_path, monkeypatch, capsys):
    """The live status line is erased before an error, so the error reads as one line."""
    import phasewalk.cli as cli

    monkeypatch.setattr(cli, "_tty", lambda: True)
    path = tmp_path / "high.toml"
    path.write_text("".join(f"[[steps]]\nfoot_x = {x}\ncom_height = 0.9\n"
                            for x in (0.0, 0.3, 0.6)))
    assert main(["sim", str(path), "--out", str(tmp_path / "h.rrd")]) == 2
    err = capsys.readouterr().err
    assert "\r\033[Kphasewalk: error: " in err and err.count("\n") == 1
    assert not (tmp_path / "h.rrd").exists()


@pytest.mark.skipif(shutil.which("make") is None or shutil.which("gcc") is None
                    and shutil.which("cc") is None, reason="needs make and a C compiler")
def test_codegen_progress_and_labelled_standalone(tmp_path, capsys):
    """codegen reports each stage as it starts; the standalone program labels every output
    and prints the solver's KKT status (exit 0 when certified)."""
    out = tmp_path / "gen"
    assert main(["codegen", str(ROOT / "problems" / "flat_terrain.toml"), "--out", str(out),
                 "--flags=-O0"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert "building the pipeline's Functions" in err[0]
    assert any("compiling phasewalk_gen.c" in ln for ln in err)
    proc = subprocess.run(["make", "-s", "-C", str(out / "standalone"), "run"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("algorithm2_left: Algorithm 2 NLP of flat_terrain's first step")
    for name in ("x", "f", "g", "lam_x", "lam_g", "lam_p"):
        i = next(i for i, ln in enumerate(lines) if ln.startswith(f"{name} ="))
        assert lines[i - 1].startswith(f"# {name}: ")
    assert "touchdown swing-ankle velocity [m/s]" in proc.stdout
    assert re.fullmatch(r"status: KKT_certified \(primal \S+ <= 1e-08, stationarity \S+ <= "
                        r"1e-06, complementarity \S+ <= 1e-06\)", lines[-1])


@pytest.mark.parametrize(("argv", "message"), [
    (["sweep", "terrain", "--out", "/proc/x.json"], "--out '/proc/x.json': cannot be written"),
    (["sweep", "push", "--out", "/proc/x.json"], "--out '/proc/x.json': cannot be written"),
    (["sweep", "terrain", "--duration", "-1"], "--duration -1: must be > 0"),
    (["sweep", "push", "--steps", "0"], "--steps '0': give step indices k >= 1"),
    (["sweep", "terrain", "--problem", "missing.toml"], "problem file = 'missing.toml'"),
], ids=["terrain-out", "push-out", "duration", "steps", "problem"])
def test_sweep_bad_paths_and_values_fail_before_running(argv, message, tmp_path, monkeypatch,
                                                        capsys):
    """Unwritable results paths and bad values: status 2, one line, before any simulation."""
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_bench_compare_prints_ratios(tmp_path, capsys):
    """--compare against the file an earlier --json wrote: one ratio per row, 'new' for none."""
    first = tmp_path / "a.json"
    assert main(["bench", "--quick", "--only", "planner", "--json", str(first)]) == 0
    rows = json.loads(first.read_text())
    capsys.readouterr()
    rows[0]["median_s"] *= 2.0  # "then" twice as slow: the ratio now / then is about 1/2
    (tmp_path / "b.json").write_text(json.dumps(rows[:1]))
    assert main(["bench", "--quick", "--only", "planner", "--compare",
                 str(tmp_path / "b.json")]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "planner: Algorithm 1" in ln)
    assert 0.05 < float(line.split()[0]) < 1.6  # about 0.5; inverted (then / now) it is ~2


@pytest.mark.parametrize(("script", "status", "message"), [
    ("#!/bin/sh\nsleep 3\n", 0, "opened"),
    ("#!/bin/sh\nexit 3\n", 1, "exited at once with status 3; no viewer opened"),
], ids=["viewer-runs", "viewer-fails"])
def test_view_reports_whether_the_viewer_opened(script, status, message, tmp_path,
                                                 monkeypatch, capsys):
    """With a display, status 0 only when the viewer is still running 2 s after its start."""
    path = _recording(tmp_path / "r.rrd")
    fake = tmp_path / "bin" / "rerun"
    fake.parent.mkdir()
    fake.write_text(script)
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:{os.environ['PATH']}")
    monkeypatch.setenv("DISPLAY", ":99")
    assert main(["view", str(path)]) == status
    captured = capsys.readouterr()
    assert message in (captured.out if status == 0 else captured.err)


def test_bench_help_names_every_suite(capsys):
    """``bench --help`` lists each suite ``--only`` accepts (the tick suite was missing)."""
    from phasewalk.bench import SUITES

    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    listed = re.search(r"comma-separated suites to run \(([^)]*)\)", text)
    assert listed is not None
    assert [n.strip() for n in listed.group(1).split(",")] == [n for n, _ in SUITES]
