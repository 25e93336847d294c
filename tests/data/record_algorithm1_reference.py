"""Record the numeric Algorithm 1 (pre-symbolic keyframes._solve) outputs as a test reference.

Run once at commit 74caf02 (before the symbolic Function replaced it), from the repository root:
PYTHONPATH=src python tests/data/record_algorithm1_reference.py
"""
import dataclasses, json, sys
import numpy as np
from phasewalk.problem import load_problem, Stance
from phasewalk.planner import plan, plan_from_state, Keyframes

def dump(p):
    ts = np.linspace(p.t_start - 0.05, p.t_end + 0.05, 23).tolist() + list(p.landing_instants)
    return {"steps": [{"index": s.index, "stance": s.stance.value, "foot": s.foot, "surface": s.surface,
                       "omega": s.omega, "apex_velocity": s.apex_velocity, "t_start": s.t_start,
                       "t_end": s.t_end, "start_state": s.start_state, "switch_state": s.switch_state}
                      for s in p.steps],
            "next_foot": p.next_foot, "next_surface": p.next_surface, "next_omega": p.next_omega,
            "next_apex_velocity": p.next_apex_velocity,
            "com": [[t] + [c for part in p.com_at(t) for c in part.tolist()] for t in ts]}

out = {}
for name in ("flat_terrain", "uneven_terrain", "push_recovery"):
    out[name] = dump(plan(load_problem(f"problems/{name}.toml")))
u = load_problem("problems/uneven_terrain.toml")
# varied keyframes: right stance first, varied speeds and heights
steps = tuple(dataclasses.replace(s, apex_velocity=v, com_height=h) for s, v, h in
              zip(u.steps, [0.5, 0.35, 0.42, 0.47, 0.38, 0.45, 0.4, 0.5], [0.49, 0.47, 0.52, 0.5, 0.46, 0.49, 0.51, 0.48]))
from phasewalk.problem import Planner
pv = u.replace(steps=steps, planner=dataclasses.replace(u.planner, first_stance=Stance.RIGHT, initial_y=0.03))
out["varied"] = dump(plan(pv))
# explicit surfaces on some steps (meeting the constructed neighbours is not needed where one side is None)
nominal = plan(u)
s = nominal.steps[2]
t = s.t_start + 0.4 * s.duration
p, v, _ = nominal.com_at(t)
kf = nominal.keyframes
sub = Keyframes(*(getattr(kf, f.name)[2:] for f in dataclasses.fields(kf)))
sub = dataclasses.replace(sub, surfaces=(s.surface,) + (None,) * (len(sub.foot_x) - 1))
re = plan_from_state(u.planner, sub, np.r_[p, v + [0.15, 0.01, 0]], t, first_index=3,
                     first_stance=s.stance, first_foot_y=s.foot[1])
out["replan_pushed"] = dump(re)
out["replan_pushed_input"] = {"state": np.r_[p, v + [0.15, 0.01, 0]].tolist(), "t": t}
json.dump(out, open("tests/data/algorithm1_reference.json", "w"), indent=0)
print("ok", len(json.dumps(out)))
