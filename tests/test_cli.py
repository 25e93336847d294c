"""Tests of the ``phasewalk`` command (cli.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from phasewalk.cli import main


def test_plan_prints_table(problems_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`phasewalk plan` prints one row per step and the final landing, exit status 0."""
    assert main(["plan", str(problems_dir / "uneven_terrain.toml")]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("uneven_terrain: 7 steps")
    assert len(out) == 2 + 7 + 1 and out[-1].startswith("landing at ζ_7")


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
    assert len(err) == 1 and "steps[0].apex_velocity" in err[0]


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
    assert "Solve_Succeeded" in out[i] and out[i + 2].split()[0] == "3"
    assert out[-1].startswith("landing at ζ_7")
