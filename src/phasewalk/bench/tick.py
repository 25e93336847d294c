"""``phasewalk bench`` suite ``tick``: the control tick on recorded states, and the C tick.

All rows run on the same recorded states (every tick of the flat walk's first ``_RECORD`` s
under ``enforced`` from 2 cm / 0.05 m/s initial errors, :func:`phasewalk.tickgen.record_states`),
each call timed on its own:

- the one-call generated tick from Python (``pw_tick``: condensed QP data + Goldfarb–Idnani in
  C) under ``assumed`` and ``enforced``, beside today's tick (generated 24-variable QP data +
  warm ProxSuite from Python, :class:`~phasewalk.control.TorqueQP`) and the condensed QP with
  generated data + ProxSuite; targets 15 µs / 25 µs median;
- the same tick called from C by the standalone program (``make`` in a temporary folder; the
  program times itself), target 5 µs median;
- the simulator's wall time per simulated second for the uneven walk with the generated tick
  and the generated RK4 steps (:func:`phasewalk.sim.dynamics.build_rk4_step`) on the Pinocchio
  engine, beside today's (generated QP data + ProxSuite, Pinocchio's RK4 from Python), target
  0.1 s;
- TSID's tick, when its environment exists (``scripts/setup_tsid.sh``); otherwise the suite
  says so on stderr.
"""

from __future__ import annotations

import dataclasses
import gc
import logging
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from phasewalk.bench.codegen import cached_library
from phasewalk.bench.core import Row, Timing
from phasewalk.bundled import bundled_problem
from phasewalk.codegen import c_compiler
from phasewalk.control import Controller, TorqueQP
from phasewalk.control.condensed import build_condensed_data
from phasewalk.control.qp import build_qp_data
from phasewalk.control.tick import CondensedQP, commanded_contact
from phasewalk.model import Biped, default_urdf, load_biped
from phasewalk.problem import ContactModel, InitialError, Problem, Stance, load_problem
from phasewalk.tickgen import RecordedStates, generated_ticks, record_states, write_states

_LOG = logging.getLogger(__name__)

__all__ = ["suite", "tsid_python"]

_RECORD = 0.5
"""Simulated seconds of the flat walk whose ticks are the recorded states [s]."""


def tsid_python() -> Path | None:
    """The TSID environment's python (``$PHASEWALK_TSID_VENV`` or the setup script's
    default folder), or None when it is not set up."""
    venv = os.environ.get("PHASEWALK_TSID_VENV") or str(
        Path.home() / ".cache" / "phasewalk" / "tsid-venv")
    exe = Path(venv) / "bin" / "python"
    return exe if exe.exists() else None


def _us(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds * 1e6:.1f} µs"


def _time_states(solve: object, states: RecordedStates, rounds: int) -> Timing:
    """Each call on its own, every recorded state, ``rounds`` times (first round untimed)."""
    stances = [Stance.LEFT if s == 0 else Stance.RIGHT for s in states.stance]
    samples = []
    enabled = gc.isenabled()
    gc.disable()  # as bench.core.time_call
    try:
        for r in range(rounds + 1):
            for i, stance in enumerate(stances):
                args = (states.q[i], states.v[i], states.p[i], states.dp[i], states.ddp[i])
                t0 = time.perf_counter()
                solve(stance, states.support[i], *args)  # type: ignore[operator]
                if r:
                    samples.append(time.perf_counter() - t0)
    finally:
        if enabled:
            gc.enable()
    return Timing.of(samples)


def _solver(qps: dict[Stance, object]) -> object:
    def call(stance: Stance, support: float, *args: np.ndarray) -> object:
        qp = qps[stance]
        qp.set_support(support)  # type: ignore[attr-defined]
        return qp.solve(*args)  # type: ignore[attr-defined]
    return call


def _python_rows(biped: Biped, problem: Problem, states: RecordedStates, rounds: int
                 ) -> tuple[list[Row], dict[ContactModel, Timing], dict[ContactModel, str]]:
    rows, fast, figures = [], {}, {}
    for model, target in ((ContactModel.ASSUMED, 15e-6), (ContactModel.ENFORCED, 25e-6)):
        control = dataclasses.replace(problem.control, contact_model=model)
        contact = commanded_contact(biped, control)
        lib = cached_library([*(build_qp_data(biped, s, biped.torque_limit, contact)
                                for s in Stance),
                              *(build_condensed_data(biped, s, biped.torque_limit, contact)
                                for s in Stance)], f"phasewalk_tick_{model.value}")
        ticks = Controller(biped, control, qp_data=generated_ticks(biped, control))
        one_call = _solver({s: ticks.qp(s) for s in Stance})
        today = _solver({s: TorqueQP(biped, control, s, data=lib.load(f"qp_data_{s.value}"))
                         for s in Stance})
        condensed = _solver({s: CondensedQP(biped, control, s,
                                            data=lib.load(f"cqp_data_{s.value}"))
                             for s in Stance})
        t_one = _time_states(one_call, states, rounds)
        t_today = _time_states(today, states, rounds)
        t_cond = _time_states(condensed, states, rounds)
        fast[model] = t_one
        figure = (f"control tick from Python, {model.value}, {len(states)} recorded flat-walk "
                  "states: one generated call (condensed QP data + Goldfarb-Idnani in C)")
        figures[model] = figure
        rows += [Row(figure, t_one, "today: generated 24-variable QP data + warm ProxSuite "
                     f"(p99 {_us(t_today.p99)})", t_today, f"<= {target * 1e6:g} µs", target),
                 Row(figure, t_one, "generated condensed QP data + warm ProxSuite (9 variables; "
                     f"p99 {_us(t_cond.p99)})", t_cond)]
    return rows, fast, figures


def _c_rows(biped: Biped, problem: Problem, states: RecordedStates,
            fast: dict[ContactModel, Timing], rounds: int) -> list[Row]:
    from phasewalk.tickgen import write_tick

    if c_compiler() is None or shutil.which("make") is None:
        _LOG.warning("bench tick: no C compiler or make; the C tick rows are skipped")
        return []
    rows = []
    for model in ContactModel:
        control = dataclasses.replace(problem.control, contact_model=model)
        with tempfile.TemporaryDirectory() as tmp:
            folder = write_tick(biped, control, tmp)
            write_states(states, folder / "states.txt")
            subprocess.run(["make", "-s", "-C", str(folder)], check=True, capture_output=True)
            out = subprocess.run([str(folder / "pw_tick_demo"), "states.txt", str(rounds)],
                                 cwd=folder, capture_output=True, text=True, check=True).stdout
        words = out.strip().splitlines()[-1].split()  # timing ticks N median_us M p99_us P ...
        n, med, p99, q1, q3 = int(words[2]), *(float(words[i]) * 1e-6 for i in (4, 6, 8, 10))
        rows.append(Row(f"control tick called from C (pw_tick_demo), {model.value}, same states",
                        Timing(med, q1, q3, n, p99, None),
                        "the same generated tick called from Python", fast[model],
                        "<= 5 µs", 5e-6))
    return rows


def _sim_rows(runs: int) -> list[Row]:
    from phasewalk.planner import plan
    from phasewalk.sim import simulate
    from phasewalk.sim.dynamics import build_rk4_step
    from phasewalk.sim.engine import PinocchioEngine
    from phasewalk.trajectory import generate

    problem = load_problem(bundled_problem("uneven_terrain.toml"))
    biped = load_biped(problem.urdf_path())
    nominal = generate(plan(problem), biped, problem.trajectory)
    contact = commanded_contact(biped, problem.control)
    lib = cached_library([*(build_qp_data(biped, s, biped.torque_limit, contact)
                            for s in Stance), *(build_rk4_step(biped, s) for s in Stance)],
                         "phasewalk_tick_sim")
    ticks = generated_ticks(biped, problem.control)
    today = {s: lib.load(f"qp_data_{s.value}") for s in Stance}
    steps = {s: lib.load(f"rk4_{s.value}") for s in Stance}
    sim = problem.simulation
    variants = {"tick+steps": (ticks, steps), "tick": (ticks, None), "today": (today, None)}
    out: dict[str, Timing] = {}
    for key, (qp_data, step_fns) in variants.items():
        samples = []
        for _ in range(runs):
            controller = Controller(biped, problem.control, qp_data=qp_data)
            for side in Stance:  # both stances' QPs built before the timer
                controller.qp(side)
            engine = PinocchioEngine(biped, sim.sim_step, sim.touchdown_tolerance, steps=step_fns)
            t0 = time.perf_counter()
            res = simulate(problem, nominal, biped=biped, controller=controller, engine=engine)
            samples.append((time.perf_counter() - t0) / max(res.t[-1] - res.t[0], 1e-9))
        out[key] = Timing.of(samples)
    figure = (f"simulator wall time per simulated second, uneven walk ({res.t[-1]:.2f} s), "
              "Pinocchio engine: generated one-call tick + generated RK4 steps; controller and "
              "engine built before the timer")
    target = "<= 0.1 s (10x faster than real time)"
    return [Row(figure, out["tick+steps"], "today: generated QP data + ProxSuite, Pinocchio "
                "RK4 from Python", out["today"], target, 0.1),
            Row(figure, out["tick+steps"], "generated tick, Pinocchio RK4 from Python",
                out["tick"])]


def _tsid_rows(biped: Biped, problem: Problem, states: RecordedStates,
               fast: dict[ContactModel, Timing], figures: dict[ContactModel, str],
               rounds: int) -> list[Row]:
    exe = tsid_python()
    if exe is None:
        _LOG.warning("bench tick: TSID is not set up (scripts/setup_tsid.sh, or "
                     "PHASEWALK_TSID_VENV); no TSID rows")
        return []
    contact = commanded_contact(biped, dataclasses.replace(
        problem.control, contact_model=ContactModel.ENFORCED))
    assert contact is not None
    driver = Path(__file__).with_name("tsid_peer.py")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        path = write_states(states, Path(tmp) / "states.txt")
        for mode, model in (("point", ContactModel.ASSUMED), ("sole", ContactModel.ENFORCED)):
            urdf = problem.urdf_path() or default_urdf()
            proc = subprocess.run([str(exe), str(driver), str(urdf), str(path),
                                   str(rounds), mode, repr(contact.half_length),
                                   repr(contact.half_width), repr(contact.friction)],
                                  capture_output=True, text=True, check=False)
            lines = proc.stdout.strip().splitlines()
            if proc.returncode != 0 or not lines or not lines[-1].startswith("timing"):
                last = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
                _LOG.warning("bench tick: the TSID peer (%s) failed: %s", mode, last)
                continue
            words = lines[-1].split()
            med, p99, q1, q3 = (float(words[i]) * 1e-6 for i in (4, 6, 8, 10))
            label = "point contact" if mode == "point" else "6D sole contact (friction, CoP)"
            if words[12] != "0":
                _LOG.warning("bench tick: TSID (%s) did not solve %s of %s ticks", mode,
                             words[12], words[2])
            rows.append(Row(figures[model], fast[model],
                            f"TSID 1.10 tick from Python ({label}, eiquadprog; own environment; "
                            f"p99 {_us(p99)})", Timing(med, q1, q3, int(words[2]), p99, None)))
    return rows


def suite(quick: bool) -> list[Row]:
    """Tick rows on recorded states (``quick``: fewer rounds, one simulation)."""
    problem = load_problem(bundled_problem("flat_terrain.toml"))
    biped = load_biped(problem.urdf_path())
    # The enforced flat walk from small initial errors (from Section 7's it fails at 0.16 s):
    # the sole's rows bind on every tick.
    record = problem.replace(
        control=dataclasses.replace(problem.control, contact_model=ContactModel.ENFORCED),
        initial_error=InitialError((-0.02, -0.02, -0.02), (-0.05, -0.05, -0.05)))
    states = record_states(record, biped, _RECORD)
    rounds = 3 if quick else 10
    python, fast, figures = _python_rows(biped, problem, states, rounds)
    peers = _tsid_rows(biped, problem, states, fast, figures, 1 if quick else 3)
    rows = [r for model in ContactModel for r in (*python, *peers)
            if r.figure == figures[model]]  # each figure's baselines together
    rows += _c_rows(biped, problem, states, fast, 20 if quick else 100)
    return rows + _sim_rows(1 if quick else 3)

