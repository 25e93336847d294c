r"""Contact limits of the flat stance foot: friction, unilateral force, CoP and yaw friction.

The stance ankle point lies on the sole plane (the guard measures the ankle height above the
terrain). The ankle torques τ_ankle act between the ground and the stance shank
(``model/contact.py``: M v̇ + h = Sᵀτ + J_ωᵀ τ_ankle + J_pᵀ f), and the foot's mass is part of
the shank in the model (its CoM 5 mm above the ankle point), so (f, τ_ankle) is the ground
wrench on the foot, taken about the ankle point, in the world frame. A pressure distribution with centre of pressure c = a + (d_x, d_y, 0) under the ankle a
and a free yaw moment τ_n gives, about a,

    τ_ankle = (c − a) × f + (0, 0, τ_n) = (d_y f_z,  −d_x f_z,  d_x f_y − d_y f_x + τ_n),

hence the centre of pressure relative to the ankle

    CoP_x = d_x = −τ_ankle,y / f_z,        CoP_y = d_y = τ_ankle,x / f_z.

For a foot of length L and width W centred under the ankle, the foot holds (no slip, no tip)
when

- unilateral force: f_z ≥ 0;
- friction: ‖(f_x, f_y)‖ ≤ μ f_z (the QP uses the inscribed pyramid |f_x|, |f_y| ≤ μ f_z/√2,
  so an enforced solution is inside the true cone);
- CoP: |τ_ankle,y| ≤ (L/2) f_z and |τ_ankle,x| ≤ (W/2) f_z;
- yaw friction: the yaw bounds of the contact wrench cone of a rectangular sole (Caron,
  Pham and Nakamura, "Stability of surface contacts for humanoid robots: closed-form formulae
  of the contact wrench cone for rectangular support areas", ICRA 2015), with X = L/2,
  Y = W/2 and the vertex friction pyramids of coefficient μ_p = μ/√2 used for the force,

      τ_z ≥ −μ_p (X + Y) f_z + |Y f_x − μ_p τ_x| + |X f_y − μ_p τ_y|,
      τ_z ≤  μ_p (X + Y) f_z − |Y f_x + μ_p τ_x| − |X f_y + μ_p τ_y|,

  eight linear rows. They are exactly the yaw moments that friction forces at the four corners
  (each in its pyramid) can produce together with the given (f, τ_x, τ_y); a test checks them
  against a linear program over the corner forces.

The ``enforced`` controller enforces a smaller sole (:meth:`ContactLimits.commanded`: the CoP
kept ``control.cop_margin`` inside every edge, ``control.yaw_margin`` of the yaw-friction moment
held back), because a real sole on a compliant ground rocks over its edge when the CoP is put
exactly on it; the monitored margins are those of the true sole.

All of these are linear in (τ_ankle, f): :func:`contact_rows` gives them as rows
``C_c (τ_ankle, f) ≤ 0``; :func:`contact_margins` evaluates the true (monitored) margins.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

import numpy as np

from phasewalk.exceptions import ProblemError
from phasewalk.model.layout import Foot

__all__ = [
    "CONTACT_GROUPS",
    "MARGIN_NAMES",
    "ContactGroup",
    "ContactLimits",
    "ContactMargins",
    "contact_margins",
    "contact_rows",
    "contact_upper",
]


class ContactGroup(enum.Enum):
    """The groups of QP inequality rows, in row order (torque rows first)."""

    TORQUE = "torque"
    FRICTION = "friction"
    NORMAL_FORCE = "normal_force"
    COP_X = "cop_x"
    COP_Y = "cop_y"
    YAW = "yaw"


CONTACT_GROUPS = tuple(ContactGroup)
"""Row groups in the order of :func:`contact_rows` (after the 6 torque rows)."""

MARGIN_NAMES = ("friction", "normal_force", "cop_x", "cop_y", "yaw")
"""Names of the five monitored margins of :func:`contact_margins`."""


@dataclass(frozen=True, slots=True)
class ContactLimits:
    """The stance foot's geometry and friction.

    Attributes:
        half_length: L/2, sagittal half size of the sole [m].
        half_width: W/2, lateral half size of the sole [m].
        friction: Coulomb coefficient μ [-].
        min_normal_force: Smallest normal force the enforced QP allows [N].
        yaw_reserve: Fraction of the yaw-friction moment μ_p (X + Y) f_z held back [-].
    """

    half_length: float
    half_width: float
    friction: float
    min_normal_force: float = 0.0
    yaw_reserve: float = 0.0

    @classmethod
    def from_foot(cls, foot: Foot, friction: float | None = None) -> ContactLimits:
        """Limits of a :class:`~phasewalk.model.layout.Foot`, optionally with another μ."""
        return cls(foot.length / 2, foot.width / 2,
                   foot.friction if friction is None else friction)

    def commanded(self, cop_margin: tuple[float, ...] | np.ndarray = (0.0, 0.0),
                  yaw_margin: float = 0.0) -> ContactLimits:
        """The limits a controller enforces: the sole shrunk by ``cop_margin`` on every edge
        (sagittal, lateral) [m] and ``yaw_margin`` of the yaw-friction moment held back [-].

        Raises:
            ProblemError: If a margin leaves no sole (``control.cop_margin`` ≥ the half size)
                or ``yaw_margin`` is outside [0, 1).
        """
        mx, my = (float(m) for m in cop_margin)
        for name, m, half in (("x", mx, self.half_length), ("y", my, self.half_width)):
            if not 0.0 <= m < half:
                raise ProblemError(f"control.cop_margin ({name})", m,
                                   f"must be >= 0 and < the sole's half size {half:g} [m]")
        if not 0.0 <= yaw_margin < 1.0:
            raise ProblemError("control.yaw_margin", yaw_margin, "must be >= 0 and < 1")
        return dataclasses.replace(self, half_length=self.half_length - mx,
                                   half_width=self.half_width - my, yaw_reserve=yaw_margin)

    @property
    def pyramid(self) -> float:
        """μ_p = μ/√2, the inscribed friction pyramid's coefficient [-]."""
        return self.friction / math.sqrt(2.0)

    def yaw_bounds(self, tau_ankle: np.ndarray, force: np.ndarray) -> tuple[float, float]:
        """(τ_z,min, τ_z,max) of the contact wrench cone for the given (f, τ_x, τ_y) [N·m]."""
        mu, lx, ly = self.pyramid, self.half_length, self.half_width
        fx, fy, fz = (float(v) for v in force)
        tx, ty = float(tau_ankle[0]), float(tau_ankle[1])
        spin = (1.0 - self.yaw_reserve) * mu * (lx + ly) * fz
        lo = -spin + abs(ly * fx - mu * tx) + abs(lx * fy - mu * ty)
        hi = spin - abs(ly * fx + mu * tx) - abs(lx * fy + mu * ty)
        return lo, hi


def contact_rows(limits: ContactLimits) -> tuple[np.ndarray, np.ndarray, list[ContactGroup]]:
    """Linear contact rows on z = (τ_ankle [3], f [3]): lower ≤ C_c z ≤ upper.

    Returns:
        C_c (17×6), its lower bounds (17) and the group of each row. Upper bounds are 0 except
        the normal-force row (+inf); lower bounds are −inf except f_z ≥ ``min_normal_force``.
    """
    mu = limits.pyramid
    lx, ly = limits.half_length, limits.half_width
    spin = (1.0 - limits.yaw_reserve) * mu * (lx + ly)
    rows: list[tuple[list[float], ContactGroup]] = [
        ([0, 0, 0, 1, 0, -mu], ContactGroup.FRICTION),
        ([0, 0, 0, -1, 0, -mu], ContactGroup.FRICTION),
        ([0, 0, 0, 0, 1, -mu], ContactGroup.FRICTION),
        ([0, 0, 0, 0, -1, -mu], ContactGroup.FRICTION),
        ([0, 0, 0, 0, 0, 1], ContactGroup.NORMAL_FORCE),
        ([0, 1, 0, 0, 0, -lx], ContactGroup.COP_X),
        ([0, -1, 0, 0, 0, -lx], ContactGroup.COP_X),
        ([1, 0, 0, 0, 0, -ly], ContactGroup.COP_Y),
        ([-1, 0, 0, 0, 0, -ly], ContactGroup.COP_Y),
    ]
    # Yaw rows of the contact wrench cone: every sign choice (s1, s2) of the absolute values.
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            # −τ_z + s1 (Y f_x − μ τ_x) + s2 (X f_y − μ τ_y) − μ (X + Y) f_z ≤ 0
            rows.append(([-s1 * mu, -s2 * mu, -1.0, s1 * ly, s2 * lx, -spin],
                         ContactGroup.YAW))
            # τ_z + s1 (Y f_x + μ τ_x) + s2 (X f_y + μ τ_y) − μ (X + Y) f_z ≤ 0
            rows.append(([s1 * mu, s2 * mu, 1.0, s1 * ly, s2 * lx, -spin],
                         ContactGroup.YAW))
    matrix = np.array([r for r, _ in rows], dtype=float)
    groups = [g for _, g in rows]
    lower = np.full(len(rows), -np.inf)
    lower[groups.index(ContactGroup.NORMAL_FORCE)] = limits.min_normal_force
    return matrix, lower, groups


def contact_upper(groups: list[ContactGroup]) -> np.ndarray:
    """Upper bounds of :func:`contact_rows`: 0, except +inf for the normal-force row."""
    return np.array([np.inf if g is ContactGroup.NORMAL_FORCE else 0.0 for g in groups])


def contact_margins(limits: ContactLimits, tau_ankle: np.ndarray, force: np.ndarray
                    ) -> np.ndarray:
    """The five monitored margins, each ≥ 0 when the foot holds.

    Args:
        limits: The foot.
        tau_ankle: Ground-to-shank ankle torques, world frame [N·m] (3).
        force: Ground force on the stance ankle, world frame [N] (3).

    Returns:
        (μ f_z − ‖f_xy‖ [N], f_z [N], L/2 − |CoP_x| [m], W/2 − |CoP_y| [m],
        the distance of τ_z to the nearer yaw bound of the wrench cone [N·m]). Without a positive normal force the CoP is undefined and its
        margins are −L/2 and −W/2.
    """
    return np.array(ContactMargins(limits)([float(x) for x in tau_ankle[:3]],
                                           [float(x) for x in force[:3]]))


class ContactMargins:
    """The margins of :func:`contact_margins` on Python floats, with the foot's constants
    computed once: their one home (:func:`contact_margins` is this on arrays). The simulator
    evaluates it twice per tick, where numpy's per-call cost on 3-vectors would be most of
    the work."""

    __slots__ = ("friction", "half_length", "half_width", "mu", "spin")

    def __init__(self, limits: ContactLimits) -> None:
        self.friction, self.mu = limits.friction, limits.pyramid
        self.half_length, self.half_width = limits.half_length, limits.half_width
        self.spin = (1.0 - limits.yaw_reserve) * self.mu * (limits.half_length
                                                            + limits.half_width)

    def __call__(self, tau_ankle: list[float], force: list[float]
                 ) -> tuple[float, float, float, float, float]:
        """(friction, normal force, CoP x, CoP y, yaw) margins of lists (τ_ankle, f)."""
        tx, ty, tz = tau_ankle
        fx, fy, fz = force
        lx, ly, mu = self.half_length, self.half_width, self.mu
        friction = self.friction * fz - math.hypot(fx, fy)
        if fz > 0.0:
            cop_x, cop_y = lx - abs(ty) / fz, ly - abs(tx) / fz
        else:
            cop_x, cop_y = -lx, -ly
        spin = self.spin * fz
        lo = -spin + abs(ly * fx - mu * tx) + abs(lx * fy - mu * ty)
        hi = spin - abs(ly * fx + mu * tx) - abs(lx * fy + mu * ty)
        return friction, fz, cop_x, cop_y, min(tz - lo, hi - tz)
