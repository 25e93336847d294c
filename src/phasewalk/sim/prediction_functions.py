"""What the adoption check's predictions (:mod:`phasewalk.sim.prospects`) evaluate their
samples with: one prebuilt Function per stance that maps a sample of the outputs (p, ṗ, p̈)
to the robot's configuration, velocity, inputs and contact wrench, symbolic or generated, and
its maps over n samples."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import cast

import casadi as ca
import numpy as np

from phasewalk.buffered import evaluate_once
from phasewalk.model import Biped
from phasewalk.model.layout import ACTUATED
from phasewalk.problem import Stance

__all__ = ["PredictionFunctions", "generated_samples", "prediction_sample", "wrench_function"]


def prediction_sample(biped: Biped, stance: Stance) -> ca.Function:
    """(p, ṗ, p̈ (9), stance ankle (3)) → q (12), v (12), τ (6), τ_ankle (3), f (3) of one
    sample: analytic IK, output accelerations, inverse dynamics (symbolic; built once per
    robot, on it)."""
    def build() -> ca.Function:
        p, dp, ddp = (ca.SX.sym(x, 9) for x in ("p", "dp", "ddp"))
        st = ca.SX.sym("stance_ankle", 3)
        q, v = biped.inverse_kinematics(stance)(p, dp, st)
        _, jr, jdr = biped.output_map(stance)(q, v)
        jp, jdp, jw = biped.stance_constraint(stance)(q, v)
        vdot = ca.solve(ca.vertcat(jr, jp), ca.vertcat(ddp - jdr, -jdp))
        rhs = biped.mass_matrix()(q) @ vdot + biped.nonlinear_effects()(q, v)
        sel = np.zeros((12, 6))
        sel[ACTUATED, :] = np.eye(6)
        u = ca.solve(ca.horzcat(ca.DM(sel), jw.T, jp.T), rhs)
        return ca.Function(f"prospect_{stance.value}", [p, dp, ddp, st], [ca.vertcat(q, v, u)])

    return cast(ca.Function, biped.cached(f"prospect_{stance.value}", build))


def generated_samples(biped: Biped) -> dict[Stance, ca.Function]:
    """:func:`prediction_sample`'s generated twins per stance, compiled once into the user's
    cache (``phasewalk.codegen.cached_library``; measured: 0.18 ms for 32 samples against
    1.3 ms for the symbolic Function).

    Raises:
        CodegenError: If generating or compiling fails.
    """
    from phasewalk.codegen import cached_library

    ones = {st: prediction_sample(biped, st) for st in Stance}
    lib = cached_library(list(ones.values()), "phasewalk_prospects")
    return {st: lib.load(f.name()) for st, f in ones.items()}


@dataclass(slots=True)
class PredictionFunctions:
    """What a prediction evaluates its samples with: the per-sample Function per stance (the
    symbolic :func:`prediction_sample`, or generated twins) and its maps over n samples,
    built by :meth:`prepare` (or on first use) and kept here (the symbolic ones on the
    robot).

    Args:
        biped: The robot.
        samples: The per-sample Functions by stance (None: the symbolic ones).
    """

    biped: Biped
    samples: Mapping[Stance, ca.Function] | None = None
    _maps: dict[tuple[Stance, int], ca.Function] = field(default_factory=dict, repr=False)

    def __call__(self, stance: Stance, n: int) -> ca.Function:
        """The map of the stance's sample Function over n samples (the stance ankle shared)."""
        if self.samples is None:  # the symbolic maps, kept on the robot
            return wrench_function(self.biped, stance, n)
        key = (stance, n)
        if key not in self._maps:
            one = self.samples[stance]
            self._maps[key] = one.map(f"{one.name()}_{n}", "serial", n, [3], [])
        return self._maps[key]

    def prepare(self, counts: tuple[int, ...]) -> None:
        """Build the maps over each of ``counts`` samples for both stances now (before the
        loop: an event then builds no Function)."""
        for stance in Stance:
            for n in counts:
                self(stance, n)

    def evaluate(self, stance: Stance, p: np.ndarray, dp: np.ndarray, ddp: np.ndarray,
                 ankle: np.ndarray) -> np.ndarray:
        """The samples (36×n: q, v, τ, τ_ankle, f) of outputs p, ṗ, p̈ (9×n each) about the
        stance ankle (3), through the map over n (:meth:`__call__`): the same values as its
        plain call, through a buffer made for this call
        (:func:`phasewalk.buffered.evaluate_once`; no conversion of the arguments to
        and from DM: 54 against 124 µs for 14 samples, measured; a buffer that outlived the
        call would hold the generated code's one work memory, ``phasewalk.buffered``)."""
        fn = self(stance, p.shape[1])
        args = [np.asarray(a, float).ravel(order="F") for a in (p, dp, ddp, ankle)]
        res = np.empty(fn.nnz_out(0))
        evaluate_once(fn, args, [res])
        return res.reshape(fn.size_out(0), order="F")


def wrench_function(biped: Biped, stance: Stance, n: int) -> ca.Function:
    """:func:`prediction_sample` mapped over n samples, built once per robot (on it)."""
    return cast(ca.Function, biped.cached(
        f"prospect_{stance.value}_{n}",
        lambda: prediction_sample(biped, stance).map(f"prospect_{stance.value}_{n}", "serial",
                                                     n, [3], [])))
