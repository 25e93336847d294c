"""Tests of the ``phasewalk`` command (cli.py)."""

from __future__ import annotations

import json
import subprocess
import sys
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
    assert "Solve_Succeeded" in out[i] and out[i + 2].split()[-1] == "[m/s]"
    assert out[i + 3].split()[0] == "3"
    assert out[-1].startswith("landing at ζ_7")
