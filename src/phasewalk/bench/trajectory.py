"""Benchmark of Algorithm 2: per-step IPOPT solve time, warm-started, beside a cold start.

The uneven-terrain problem is used with its CoM height pinned to 0.49 m above the footholds
(the hip ~0.60 m up; a hip 0.66 m up is out of the 0.7 m legs' reach at the switches between
low and high footholds).
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

from phasewalk.bench.core import Row, Timing
from phasewalk.bundled import bundled_problem
from phasewalk.model import load_biped
from phasewalk.planner import plan
from phasewalk.problem import load_problem
from phasewalk.trajectory import algorithm2, generate

__all__ = ["suite"]

_PROBLEM = "uneven_terrain.toml"
_COM_HEIGHT = 0.49


def _timing(samples: list[float]) -> Timing:
    if len(samples) >= 2:
        q = statistics.quantiles(samples, n=4)
        return Timing(statistics.median(samples), q[0], q[2], len(samples))
    return Timing(samples[0], samples[0], samples[0], 1)


def suite(quick: bool) -> list[Row]:
    """Median per-step solve of Algorithm 2 over the uneven plan's steps, warm-started from
    the previous step of the same stance, beside cold starts of the same NLPs."""
    problem = load_problem(bundled_problem(_PROBLEM))
    problem = problem.replace(steps=tuple(dataclasses.replace(s, com_height=_COM_HEIGHT)
                                          for s in problem.steps))
    biped = load_biped()
    nominal_plan = plan(problem)
    settings = problem.trajectory
    nominal = generate(nominal_plan, biped, settings)
    params = [rec.parameters for rec in nominal.steps]
    x_cold = np.r_[0.0, 0.0, -settings.min_touchdown_speed, np.full(3, 0.3)]
    warm_s, cold_s = [], []
    for _ in range(2 if quick else 10):
        last: dict[object, dict[str, np.ndarray]] = {}
        for rec, p in zip(nominal.steps, params, strict=True):
            a2 = algorithm2(biped, rec.stance)
            prev = last.get(rec.stance)
            t0 = time.perf_counter()
            if prev is None:
                _, raw = a2.solve(p, settings, x_cold, step=rec.index)
            else:
                _, raw = a2.solve(p, settings, prev["x"], step=rec.index,
                                  lam_x0=prev["lam_x"], lam_g0=prev["lam_g"])
            dt = time.perf_counter() - t0
            if prev is not None:
                warm_s.append(dt)
            last[rec.stance] = raw
            t0 = time.perf_counter()
            a2.solve(p, settings, x_cold, step=rec.index)
            cold_s.append(time.perf_counter() - t0)
    return [Row(f"Algorithm 2 per-step IPOPT solve, {len(nominal.steps)}-step uneven plan "
                "(warm-started)", _timing(warm_s), "cold start of the same NLP",
                _timing(cold_s), "< 20 ms", 0.02)]

