"""Benchmark rows of the default supervisor's re-plan with its candidates and adoption check.

Detection -> adopted references with the
candidates and the adoption check (``replanning.adoption = "predicted"``: candidates built,
ranked by the reduced model, checked best first until one passes), over lateral and sagittal
pushes of step 3 fed to a :class:`~phasewalk.sim.walk.Replanner` tick by tick, Algorithm 2
through the generated chains (:mod:`phasewalk.trajectory.chain`), beside the single re-plan and
the same supervisor with Algorithm 2 step by step (measured in the same run); and on the same
pushes the judged jumps' one prediction of the plan in effect (``Replanner.judges``) beside the
single re-plan (:func:`phasewalk.bench.replan.suite` calls :func:`adoption_rows`)."""

from __future__ import annotations

import time

import numpy as np

from phasewalk.bench.core import Row, Timing
from phasewalk.model import Biped
from phasewalk.problem import Problem
from phasewalk.sim.walk import FIRST_STEPS, Replanner, Solvers
from phasewalk.trajectory import NominalTrajectory

__all__ = ["adoption_rows"]


def _adoption_samples(problem: Problem, biped: Biped, nominal: NominalTrajectory,
                      solvers: Solvers) -> dict[str, list[float]]:
    """Wall and thread CPU times [s] of the default supervisor's re-plan (``wall``, ``cpu``:
    candidates, ranking, Algorithm 2 and predictions of the candidates checked, the chosen
    one's first references) and the number checked (``checked``) per re-plan event, over
    pushes of step 3 (±y 0.15–0.3 m/s and +x 0.2–0.3 m/s at 30–90 % of the step), each fed
    as Pinocchio-IK states of the reference, the last with the jump. Events without a re-plan
    (inside R, and the plan in effect not predicted to fail: ``supervisor.doomed``; nothing
    adopted, no event) are not samples of those; every judged jump (inside R, the plan in
    effect predicted, ``Replanner.judges``) is a sample of ``judge`` and ``judge_cpu`` (wall
    and thread CPU time of its prediction; ``doomed``: 1 where it triggered the re-plan)."""
    from phasewalk.sim.reference import TickState

    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    dt = problem.simulation.control_period
    jumps = [(0.0, m) for m in (0.15, 0.2, 0.25, 0.3)] + [(0.0, -m) for m in (0.2, 0.3)] + \
        [(m, 0.0) for m in (0.2, 0.3)]
    out: dict[str, list[float]] = {"wall": [], "cpu": [], "checked": [], "first": [],
                                   "judge": [], "judge_cpu": [], "doomed": []}
    for jx, jy in jumps:
        for phase in (0.3, 0.5, 0.7, 0.9):
            sup = Replanner(problem, biped, nominal.plan, nominal, solvers=solvers)
            t_push = s3.t_start + phase * s3.duration
            for i in range(4):
                t = t_push + (i - 3) * dt
                rp, rdp, _ = nominal.step_reference(3, t)
                q, v = biped.solve_inverse_kinematics(s3.stance, rp, rdp, np.asarray(s3.foot))
                v = v.copy()
                if i == 3:
                    v[0:2] += (jx, jy)
                c0 = time.thread_time()
                sup(TickState(t, q, v, 3, s3.stance))
                cpu = time.thread_time() - c0
            out["judge"] += [j.wall for j in sup.judges]
            out["judge_cpu"] += [j.cpu for j in sup.judges]
            out["doomed"] += [float(j.doomed) for j in sup.judges]
            if sup.compute_time > 0.0 and (sup.pending is not None or sup.events):
                out["wall"].append(sup.compute_time)
                out["cpu"].append(cpu)
                # the first references' part (a decline: all of it), without the rest
                pend = sup.pending
                out["first"].append(sup.compute_time if pend is None
                                    else pend.record.wall_first)
                data = [e.data for e in sup.events if e.data and "checked" in e.data]
                out["checked"].append(data[-1]["checked"] if data else  # 0: none built
                                      sup.last_data.get("checked", 0.0))
    return out


def adoption_rows(problem: Problem, biped: Biped, nominal: NominalTrajectory, gen: Solvers,
                   g: dict[str, list[float]]) -> list[Row]:
    """The default supervisor's candidates and adoption check (:func:`_adoption_samples`)
    with Algorithm 2 through the generated chains (``trajectory.chain``; step by step without
    them), beside the single re-plan ``g`` and the same supervisor with the generated
    Algorithm 2 step by step, measured in the same run."""
    from phasewalk.bench.replan_chained import generated_chains

    chained = generated_chains(biped)
    ad = _adoption_samples(problem, biped, nominal, gen)
    ch = ad if chained is None else _adoption_samples(
        problem, biped, nominal, Solvers(gen.replan, chained, gen.qp_data))
    checked = np.asarray(ch["checked"], float)
    how = "step by step" if chained is None else "through the generated chains"
    what = (f"{len(ch['wall'])} re-plan events, {np.mean(checked):.1f} candidates "
            f"checked on average, Algorithm 2 {how}; single re-plan = NLP + plan + "
            f"Algorithm 2 x {FIRST_STEPS}")
    rows = [Row(f"detection -> adopted references with candidates and adoption check "
                f"(default supervisor, generated; {what}), wall", Timing.of(ch["wall"]),
                "single re-plan, generated, wall", Timing.of(g["first"]),
                "<= 10 ms (replanning.latency)", 10e-3),
            Row("detection -> adopted references with candidates and adoption check, "
                "generated, thread CPU", Timing.of(ch["cpu"]),
                "single re-plan, generated, thread CPU", Timing.of(g["first_cpu"]),
                "<= 10 ms (replanning.latency)", 10e-3)]
    if chained is not None:
        rows.append(Row("detection -> adopted references with candidates and adoption check, "
                        "generated chains, thread CPU", Timing.of(ch["cpu"]),
                        "the same supervisor, Algorithm 2 step by step, thread CPU",
                        Timing.of(ad["cpu"])))
    rows.append(Row("detection -> adopted first references (steps k .. k + H + 2, the rest of "
                    "the horizon after them; a decline: the whole decision), same events, wall",
                    Timing.of(ch["first"]), "the whole horizon, wall", Timing.of(ch["wall"])))
    if ch["judge"]:  # the re-planning path's, before any re-plan: not the control tick's
        judged = (f"{len(ch['judge'])} pushes inside R, {int(sum(ch['doomed']))} of them "
                  "doomed and re-planned for")
        rows += [Row(f"judged jump: the plan in effect predicted from the measured state "
                     f"(one prediction, {judged}; re-planning path, not in the supervisor's "
                     "per-tick time), wall", Timing.of(ch["judge"]),
                     "single re-plan, generated, wall", Timing.of(g["first"])),
                 Row("judged jump, the same predictions, thread CPU",
                     Timing.of(ch["judge_cpu"]), "single re-plan, generated, thread CPU",
                     Timing.of(g["first_cpu"]))]
    return rows
