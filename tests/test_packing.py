"""Tests of the named vector layouts (phasewalk/packing.py) against the vectors they name."""

from __future__ import annotations

import numpy as np
import pytest

from phasewalk.bundled import bundled_problem
from phasewalk.exceptions import ProblemError
from phasewalk.model import load_biped
from phasewalk.packing import Packer, entries, layout_size, pack, unpack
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
    with pytest.raises(ProblemError, match="layout entry.*'c'.*must be one of a, b"):
        entries(layout, "c")


def test_packer_writes_the_joined_entries_in_place() -> None:
    """``Packer.into`` writes Algorithm 2's p from random named entries (scalars, lists,
    arrays of any shape) into a buffer at an offset: element for element the concatenation
    of the flattened entries (an independent reference, not ``pack``), nothing outside its
    window touched; a new vector (``Packer()``, ``pack``) is the same."""
    rng = np.random.default_rng(11)
    values = {}
    for i, (name, size) in enumerate(PARAMETERS):
        v = rng.normal(size=size)
        values[name] = float(v[0]) if size == 1 and i % 2 else \
            v.reshape(-1, 3) if size % 3 == 0 and size > 3 else v.tolist()
    want = np.concatenate([np.ravel(values[n]) for n, _ in PARAMETERS])
    packer = Packer(PARAMETERS, "demo p")
    buf = np.full(packer.size + 7, -5.0)
    assert packer.into(buf, values, 4) is buf
    np.testing.assert_array_equal(buf[4:4 + packer.size], want)
    np.testing.assert_array_equal(np.r_[buf[:4], buf[4 + packer.size:]], np.full(7, -5.0))
    np.testing.assert_array_equal(packer(values), want)
    np.testing.assert_array_equal(pack(PARAMETERS, values, "demo"), want)


def test_packer_names_a_bad_entry_or_buffer() -> None:
    """A wrong-length or missing entry raises naming the field and the size allowed, and a
    buffer too short for the layout at its offset is refused (nothing written past it)."""
    packer = Packer((("a", 2), ("b", 1)), "demo")
    buf = np.zeros(3)
    with pytest.raises(ProblemError, match=r"demo b.*\[1\.0, 2\.0\].*must have 1 entries"):
        packer.into(buf, {"a": [1.0, 2.0], "b": [1.0, 2.0]})
    with pytest.raises(ProblemError, match="demo a.*must be given .2 entries"):
        packer.into(buf, {"b": 1.0})
    with pytest.raises(ProblemError, match="demo buffer.*at least 4 entries"):
        packer.into(buf, {"a": [1.0, 2.0], "b": 3.0}, 1)
    with pytest.raises(ProblemError, match="demo buffer"):
        packer.into(np.zeros(3, dtype=np.float32), {"a": [1.0, 2.0], "b": 3.0})


def test_unpack_refuses_a_vector_too_short_for_its_layout() -> None:
    """A vector (numpy or SX) shorter than the layout from its start raises ProblemError
    naming the layout's entries and both lengths (instead of short or empty entries); one
    that holds the window, longer or exact, unpacks."""
    import casadi as ca

    layout = (("a", 2), ("b", 3))
    with pytest.raises(ProblemError, match=r"layout \(a, b\) length.*4.*at least 5"):
        unpack(layout, np.zeros(4))
    with pytest.raises(ProblemError, match=r"length.*6.*from entry 2 \(at least 7\)"):
        unpack(layout, np.zeros(6), 2)
    with pytest.raises(ProblemError, match=r"layout \(a, b\) length.*4"):
        unpack(layout, ca.SX.sym("v", 4))
    assert unpack(layout, ca.SX.sym("v", 5))["b"].numel() == 3
    assert unpack(layout, np.arange(7.0), 2)["b"].tolist() == [4.0, 5.0, 6.0]
    with pytest.raises(ProblemError, match=r"x, p, evaluation, certificate, …"):
        unpack(STEP_OUTPUTS, np.zeros(_N_OUT - 1))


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
