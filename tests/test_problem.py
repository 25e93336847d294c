"""Tests of problem-file validation and the TOML round trip (phasewalk.problem)."""

from __future__ import annotations

from pathlib import Path

import pytest

from phasewalk.exceptions import PhasewalkError
from phasewalk.problem import Problem, Stance, dump_problem, load_problem

BASE = """
[planner]
step_width = 0.2
initial_x = -0.15

[[steps]]
foot_x = 0.0

[[steps]]
foot_x = 0.3
"""


def _load(tmp_path: Path, text: str) -> Problem:
    f = tmp_path / "p.toml"
    f.write_text(text)
    return load_problem(f)


def test_valid_base(tmp_path: Path) -> None:
    """The minimal base file loads with its defaults."""
    p = _load(tmp_path, BASE)
    assert p.n_steps == 2 and p.planner.first_stance is Stance.LEFT and p.name == "p"


def test_unknown_key_suggests(tmp_path: Path) -> None:
    """An unknown key names the table and suggests the closest allowed key."""
    with pytest.raises(PhasewalkError, match=r"planner\.step_widht.*did you mean 'step_width'"):
        _load(tmp_path, BASE.replace("step_width", "step_widht"))


def test_wrong_type(tmp_path: Path) -> None:
    """A string where a number belongs names the field."""
    with pytest.raises(PhasewalkError, match=r"planner\.step_width.*must be a number"):
        _load(tmp_path, BASE.replace("step_width = 0.2", 'step_width = "wide"'))


def test_nan_and_inf(tmp_path: Path) -> None:
    """NaN and inf are rejected as not finite."""
    for bad in ("nan", "inf"):
        with pytest.raises(PhasewalkError, match=r"planner\.step_width.*must be finite"):
            _load(tmp_path, BASE.replace("step_width = 0.2", f"step_width = {bad}"))


def test_out_of_range(tmp_path: Path) -> None:
    """A negative apex velocity names the step and the allowed range."""
    with pytest.raises(PhasewalkError, match=r"steps\[k=2\]\.apex_velocity = -0\.2.*must be > 0"):
        _load(tmp_path, BASE + "apex_velocity = -0.2\n")


def test_non_increasing_footholds(tmp_path: Path) -> None:
    """Footholds must increase along x."""
    with pytest.raises(PhasewalkError, match=r"steps\[k=2\]\.foot_x.*footholds increase"):
        _load(tmp_path, BASE.replace("foot_x = 0.3", "foot_x = -0.1"))


def test_missing_required(tmp_path: Path) -> None:
    """A step without foot_x names the missing field; a file without steps too."""
    with pytest.raises(PhasewalkError, match=r"steps\[k=2\]\.foot_x.*is required"):
        _load(tmp_path, BASE.replace("foot_x = 0.3", "apex_velocity = 0.4"))
    with pytest.raises(PhasewalkError, match=r"steps.*is required"):
        _load(tmp_path, "[planner]\nstep_width = 0.2\n")


def test_bad_enum(tmp_path: Path) -> None:
    """An unknown stance lists the allowed values."""
    with pytest.raises(PhasewalkError, match=r"planner\.first_stance.*'left', 'right'"):
        _load(tmp_path, BASE.replace("initial_x = -0.15", 'initial_x = -0.15\nfirst_stance = "up"'))


def test_wrong_list_length(tmp_path: Path) -> None:
    """A 2-entry initial error or surface is rejected: exactly 3 entries."""
    with pytest.raises(PhasewalkError, match=r"initial_error\.position.*exactly 3"):
        _load(tmp_path, BASE + "\n[initial_error]\nposition = [0.1, 0.2]\n")
    with pytest.raises(PhasewalkError, match=r"steps\[k=2\]\.surface.*exactly 3"):
        _load(tmp_path, BASE + "surface = [0.0, 0.6]\n")


def test_not_toml(tmp_path: Path) -> None:
    """A file that is not TOML is a ProblemError naming the file."""
    with pytest.raises(PhasewalkError, match=r"is not valid TOML"):
        _load(tmp_path, "this is = = not toml")


def test_missing_file(tmp_path: Path) -> None:
    """A missing file is a ProblemError."""
    with pytest.raises(PhasewalkError, match=r"does not exist"):
        load_problem(tmp_path / "nope.toml")


@pytest.mark.parametrize("name", ["flat_terrain", "uneven_terrain"])
def test_round_trip(tmp_path: Path, problems_dir: Path, name: str) -> None:
    """dump_problem then load_problem gives an equal Problem (bundled files and a surface)."""
    p = load_problem(problems_dir / f"{name}.toml")
    steps = (p.steps[0].__class__(foot_x=-0.05, surface=(0.1, 0.0, 0.64)),) + p.steps[1:]
    for q in (p, p.replace(steps=steps)):
        out = tmp_path / f"{name}.toml"
        dump_problem(q, out)
        back = load_problem(out)
        assert back.replace(base_dir=q.base_dir) == q.replace(name=back.name)


def test_readme_problem_reference_is_current() -> None:
    """README.md embeds exactly the reference table generated from the dataclasses."""
    from pathlib import Path

    from phasewalk.problem import reference_table

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    block = text.split("<!-- reference:start -->\n", 1)[1].split("<!-- reference:end -->", 1)[0]
    assert block.strip() == reference_table().strip()
