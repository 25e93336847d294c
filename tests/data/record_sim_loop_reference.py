"""Record the simulation loop's trajectory (generated tick + generated RK4 steps) as a reference.

First run at main d8ddbac (the loop before its per-tick Python was cut; the cut loop matched it
to 1e-9 on branch s4-tc). Re-run at the merge of the terrain-aware ankle window (issue 14), which
moves the uneven walk's nominal outputs by 8.6e-9 (the loop then by 2.8e-8); re-run when the
window's height over the lowest foothold moved step 1's rise swing (issue 14, branch s5-14), and
again when a rise's window dropped by half the rise instead (touchdown 0.53146 → 0.53140 s,
the same events); from the root:
PYTHONPATH=src python tests/data/record_sim_loop_reference.py
It writes tests/data/sim_loop_reference.npz: the uneven walk's first 0.9 s on the Pinocchio
engine, every per-tick array of the SimResult at every 5th tick, the tick times, the events.
"""
import numpy as np
from phasewalk.bench.codegen import cached_library
from phasewalk.bundled import bundled_problem
from phasewalk.control import Controller
from phasewalk.model import load_biped
from phasewalk.planner import plan
from phasewalk.problem import Stance, load_problem
from phasewalk.sim import simulate
from phasewalk.sim.dynamics import build_rk4_step
from phasewalk.sim.engine import PinocchioEngine
from phasewalk.tickgen import generated_ticks
from phasewalk.trajectory import generate

FIELDS = ("q", "v", "y", "dy", "p_ref", "tau", "force", "margins", "step", "stance", "bundle",
          "active", "residual", "command_margins", "ground_moment", "command_force")
problem = load_problem(bundled_problem("uneven_terrain.toml"))
biped = load_biped(problem.urdf_path())
nominal = generate(plan(problem), biped, problem.trajectory)
lib = cached_library([build_rk4_step(biped, s) for s in Stance], "phasewalk_rk4")
steps = {s: lib.load(f"rk4_{s.value}") for s in Stance}
sim = problem.simulation
res = simulate(problem, nominal, biped=biped, duration=0.9,
               controller=Controller(biped, problem.control,
                                     qp_data=generated_ticks(biped, problem.control)),
               engine=PinocchioEngine(biped, sim.sim_step, sim.touchdown_tolerance, steps=steps))
out = {name: np.asarray(getattr(res, name))[::5] for name in FIELDS}
out["t"] = res.t
out["event_times"] = np.array([e.time for e in res.events])
out["event_kinds"] = np.array([e.kind.value for e in res.events])
out["completed"] = np.array(res.outcome.completed)
np.savez_compressed("tests/data/sim_loop_reference.npz", **out)
print(len(res.t), "ticks;", [(e.kind.value, round(e.time, 4)) for e in res.events])
