"""Tests of the named vector layouts (phasewalk/packing.py) against the vectors they name."""

from __future__ import annotations

import numpy as np
import pytest

from phasewalk.bundled import bundled_problem
from phasewalk.exceptions import ProblemError
from phasewalk.model import load_biped
from phasewalk.packing import entries, layout_size, pack, unpack
from phasewalk.problem import Stance, load_problem
from phasewalk.trajectory import algorithm2
from phasewalk.trajectory.algorithm2_nlp import (
    EVALUATION,
    N_G,
    N_PARAMETERS,
    N_X,
    PARAMETERS,
    pack_parameters,
    unpack_parameters,
)
from phasewalk.trajectory.chain import _N_OUT, _N_STEP, STEP_INPUTS, STEP_OUTPUTS, TAIL_INPUTS


def test_pack_joins_in_layout_order_and_unpack_splits_back() -> None:
    """Algorithm 2's p packed from random named entries is their concatenation in
    ``PARAMETERS``' order; ``unpack`` and ``entries`` give each entry back exactly."""
    rng = np.random.default_rng(7)
    values = {name: rng.normal(size=size) for name, size in PARAMETERS}
    p = pack_parameters(**values)
    np.testing.assert_array_equal(p, np.concatenate([values[n] for n, _ in PARAMETERS]))
    for name, part in unpack_parameters(p).items():
        np.testing.assert_array_equal(part, values[name])
        np.testing.assert_array_equal(p[entries(PARAMETERS, name)], values[name])
    layout = (("a", 2), ("b", 1))
    long = np.arange(10.0)
    assert {k: v.tolist() for k, v in unpack(layout, long, 4).items()} == {"a": [4.0, 5.0],
                                                                          "b": [6.0]}


def test_pack_names_a_missing_or_wrong_sized_entry() -> None:
    """A missing entry and an entry of the wrong size raise ProblemError naming it."""
    layout = (("a", 2), ("b", 1))
    with pytest.raises(ProblemError, match="demo b.*must be given"):
        pack(layout, {"a": [1.0, 2.0]}, "demo")
    with pytest.raises(ProblemError, match=r"demo a.*\[1\.0\].*must have 2 entries"):
        pack(layout, {"a": [1.0], "b": 3.0}, "demo")


def test_layouts_are_the_sizes_of_the_nlp_and_its_evaluation() -> None:
    """``EVALUATION`` has the evaluation Function's output sizes, ``N_PARAMETERS``, ``N_X``,
    ``N_G`` the NLP's p, x and g; the chain's layouts hold them in place (its bounds' sizes)."""
    problem = load_problem(bundled_problem("push_recovery.toml"))
    a2 = algorithm2(load_biped(problem.urdf_path()), Stance.LEFT)
    ev = a2.evaluate
    assert tuple((ev.name_out(i), ev.numel_out(i)) for i in range(ev.n_out())) == EVALUATION
    assert (a2.problem["p"].numel(), a2.problem["x"].numel(), a2.problem["g"].numel()) == \
        (N_PARAMETERS, N_X, N_G) == (layout_size(PARAMETERS), 6, 43)
    tail, step, out = dict(TAIL_INPUTS), dict(STEP_INPUTS), dict(STEP_OUTPUTS)
    assert (tail["lbx"], tail["lbg"], step["p"], step["x0"], out["x"], out["p"]) == \
        (N_X, N_G, N_PARAMETERS, N_X, N_X, N_PARAMETERS)
    assert out["evaluation"] == layout_size(EVALUATION) == 49
    assert (_N_STEP, _N_OUT) == (layout_size(STEP_INPUTS), layout_size(STEP_OUTPUTS))


def test_chained_ipopt_records_are_the_step_by_step_records() -> None:
    """A re-plan through IPOPT chains (chain_ipopt: inputs packed and outputs unpacked by the
    chain's layouts) gives the step-by-step path's records with the same solvers, field by
    field: x, p, every entry of the evaluation (θ⁻, θ̇⁻, θ̇⁺, Λ, post-impact velocities, the
    residual), the curves and the multipliers (measured: identical; checked to 1e-12)."""
    from phasewalk.planner import ReplanSolver, plan
    from phasewalk.trajectory import complete, generate, regenerate
    from phasewalk.trajectory.chain_ipopt import ipopt_chained
    from phasewalk.trajectory.solver_options import replan_ipopt_options

    problem = load_problem(bundled_problem("push_recovery.toml"))
    biped = load_biped(problem.urdf_path())
    nominal = generate(plan(problem), biped, problem.trajectory)
    solvers = {s: algorithm2(biped, s, "ipopt", replan_ipopt_options()) for s in Stance}
    chained = ipopt_chained(biped, solvers)
    r = problem.replanning
    s3 = next(s for s in nominal.plan.steps if s.index == 3)
    t = s3.t_start + 0.3 * s3.duration
    p, dp, _ = nominal.step_reference(3, t)
    start = np.r_[p[0:3] + nominal.com_offset, dp[0:3] + [0.2, 0.0, 0.0]]
    res = ReplanSolver(r.horizon, r.strategy, problem.planner.gravity).solve(
        nominal.plan, problem.planner, r, t, start, step=3, swing_foot=p[6:9])
    out = []
    for solver in (solvers, chained):
        first = regenerate(nominal, res.plan, biped, from_step=3, solver=solver, steps=2)
        out.append([q for q in complete(first, biped, solver=solver, previous=nominal).steps
                    if q.index >= 3])
    fields = ("touchdown_velocity", "parameters", "post_velocity", "residual", "impulse", "q",
              "v_minus", "v_plus", "swing_control", "trunk_control", "target_velocity")
    assert len(out[0]) == len(out[1]) >= 3
    for a, b in zip(*out, strict=True):
        assert (a.index, a.status) == (b.index, b.status)
        for f in fields:
            np.testing.assert_allclose(getattr(b, f), getattr(a, f), rtol=0, atol=1e-12,
                                       err_msg=f"step {a.index} {f}")
        for ma, mb in zip(a.multipliers, b.multipliers, strict=True):
            np.testing.assert_allclose(mb, ma, rtol=0, atol=1e-12)
