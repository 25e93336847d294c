"""The ``tick`` bench suite's TSID peer: found by its environment, run on recorded states."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from phasewalk.bench.tick import tsid_python
from phasewalk.model import load_biped
from phasewalk.model.biped import default_urdf
from phasewalk.problem import Control, Stance
from phasewalk.tickgen import RecordedStates, read_states, write_states


def test_tsid_environment_is_found_by_its_variable(tmp_path, monkeypatch) -> None:
    """PHASEWALK_TSID_VENV names the environment; without its python there is no peer."""
    monkeypatch.setenv("PHASEWALK_TSID_VENV", str(tmp_path))
    assert tsid_python() is None
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "python").write_text("")
    assert tsid_python() == tmp_path / "bin" / "python"


def _states(n: int) -> RecordedStates:
    biped = load_biped()
    rng = np.random.default_rng(1)
    rows = []
    for k in range(n):
        p = np.array([0.0, 0.1, 0.6, 0, 0, 0, 0.05, -0.1, 0.05]) + rng.uniform(-0.01, 0.01, 9)
        stance = Stance.LEFT if k % 2 == 0 else Stance.RIGHT
        q, v = biped.solve_inverse_kinematics(stance, p, rng.uniform(-0.1, 0.1, 9),
                                              np.array([0.0, 0.1 if k % 2 == 0 else -0.1, 0]))
        rows.append((k % 2, q, v, p, np.zeros(9), np.zeros(9), 1.0))
    c = Control()
    return RecordedStates(np.array([r[0] for r in rows]),
                          *(np.array([r[i] for r in rows]) for i in range(1, 6)),
                          np.ones(n), np.full(9, c.kp), np.full(9, c.kd), c.regularization)


def test_states_file_round_trips(tmp_path) -> None:
    """write_states/read_states keep every number exactly (%.17g)."""
    states = _states(4)
    back = read_states(write_states(states, tmp_path / "s.txt"))
    for name in ("stance", "q", "v", "p", "dp", "ddp", "support", "kp", "kd"):
        np.testing.assert_array_equal(getattr(back, name), getattr(states, name))
    assert back.reg == states.reg


@pytest.mark.skipif(tsid_python() is None, reason="no TSID environment (scripts/setup_tsid.sh)")
@pytest.mark.parametrize("mode", ["point", "sole"])
def test_tsid_peer_solves_recorded_states(tmp_path, mode: str) -> None:
    """TSID's tick runs on the states in its own environment and solves every QP."""
    path = write_states(_states(6), tmp_path / "states.txt")
    driver = Path(__file__).parents[1] / "src" / "phasewalk" / "bench" / "tsid_peer.py"
    out = subprocess.run([str(tsid_python()), str(driver), str(default_urdf()), str(path), "1", mode, "0.1",
                          "0.05", "0.8"], capture_output=True, text=True, check=True).stdout
    words = out.strip().splitlines()[-1].split()
    assert words[:3] == ["timing", "ticks", "6"] and words[-2:] == ["failed", "0"]
