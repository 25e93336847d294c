r"""Physical checks of a touchdown impact: the ground pushes, within friction, the old foot lifts.

The impact map Δ_f of Eq. 11 (:mod:`phasewalk.model.impact`) is the rigid, perfectly plastic
impact at the landing ankle: it solves for the impulse Λ that stops the ankle, whatever its
sign. It is physical only if

* the impulse pushes: its component along the terrain normal n (upwards) is Λ_n = Λ·n ≥ 0 — a
  negative Λ_n would be the ground pulling the foot down (the foot would in truth not stay);
* it lies in the friction cone: ‖Λ − Λ_n n‖ ≤ μ Λ_n — else the foot slides during the impact;
* the old stance foot lifts off: the single-contact map leaves it unconstrained, so its
  post-impact velocity along n must be ≥ 0 — a downward velocity means it would be driven into
  the ground, a double impact the map does not model (Assumption 2d takes the double support as
  instantaneous).

:func:`check_impact` evaluates the three on one impact; the simulator reports each violation
as an event.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from phasewalk.exceptions import ModelError
from phasewalk.model.biped import Biped
from phasewalk.model.layout import BipedFrame
from phasewalk.problem import Stance

__all__ = ["ImpactCheck", "check_impact"]


@dataclass(frozen=True, slots=True)
class ImpactCheck:
    """The physical conditions of one impact.

    Attributes:
        normal_impulse: Λ_n, the impulse along the terrain normal (> 0: the ground pushes) [N·s].
        tangential_impulse: ‖Λ − Λ_n n‖ [N·s].
        friction: The friction coefficient μ the cone was checked with [-].
        trailing_velocity: Post-impact velocity of the old stance ankle along n (≥ 0: it lifts
            off) [m/s].
        tolerance: Slack of the three checks [N·s, m/s].
    """

    normal_impulse: float
    tangential_impulse: float
    friction: float
    trailing_velocity: float
    tolerance: float

    @property
    def pushes(self) -> bool:
        """Λ_n ≥ −tolerance."""
        return self.normal_impulse >= -self.tolerance

    @property
    def in_friction_cone(self) -> bool:
        """‖Λ_t‖ ≤ μ Λ_n + tolerance."""
        return self.tangential_impulse <= self.friction * self.normal_impulse + self.tolerance

    @property
    def lifts_off(self) -> bool:
        """The old stance ankle's normal velocity ≥ −tolerance."""
        return self.trailing_velocity >= -self.tolerance

    def violations(self) -> tuple[tuple[str, str, float], ...]:
        """(key, text, value) per violated condition, in the order of the module docstring."""
        out = []
        if not self.pushes:
            out.append(("impulse_normal", f"impact: the ground pulls (normal impulse "
                        f"{self.normal_impulse:.4g} N·s)", self.normal_impulse))
        if not self.in_friction_cone:
            ratio = (self.tangential_impulse / self.normal_impulse if self.normal_impulse > 0
                     else np.inf)
            out.append(("impulse_friction", f"impact: impulse outside the friction cone "
                        f"(|tangential|/normal = {ratio:.4g} > mu = {self.friction:g})",
                        self.tangential_impulse - self.friction * self.normal_impulse))
        if not self.lifts_off:
            out.append(("trailing_velocity", f"impact: the old stance foot is driven into the "
                        f"ground ({self.trailing_velocity:.4g} m/s), no lift-off",
                        self.trailing_velocity))
        return tuple(out)


def check_impact(biped: Biped, landing: Stance, q: np.ndarray, v_plus: np.ndarray,
                 impulse: np.ndarray, friction: float,
                 normal: tuple[float, float, float] = (0.0, 0.0, 1.0),
                 tolerance: float = 1e-9) -> ImpactCheck:
    """The three conditions of the module docstring for one impact.

    Args:
        biped: The robot.
        landing: The foot that touched down.
        q: Configuration at the impact (12).
        v_plus: Post-impact velocity (12).
        impulse: Ground impulse on the landing ankle, world frame [N·s] (3; the linear part
            when longer).
        friction: Friction coefficient μ > 0.
        normal: Upward unit normal of the landing terrain.
        tolerance: Slack of the checks [N·s, m/s].

    Raises:
        ModelError: If friction is not positive, the normal has zero length or the impulse has
            fewer than 3 entries.
    """
    if not friction > 0:
        raise ModelError(f"friction = {friction!r}: must be > 0")
    n = np.asarray(normal, dtype=float)
    if np.linalg.norm(n) == 0:
        raise ModelError("normal: must be a non-zero vector")
    n = n / np.linalg.norm(n)
    lam = np.asarray(impulse, dtype=float).ravel()
    if lam.size < 3:
        raise ModelError(f"impulse: {lam.size} entries, need the 3 of the linear impulse")
    lam = lam[:3]
    lam_n = float(lam @ n)
    model = biped.model
    data = model.createData()
    fid = biped.frame_id(BipedFrame.ankle(landing.other))
    pin.forwardKinematics(model, data, np.asarray(q, float), np.asarray(v_plus, float))
    pin.updateFramePlacement(model, data, fid)
    vel = np.array(pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear)
    return ImpactCheck(normal_impulse=lam_n,
                       tangential_impulse=float(np.linalg.norm(lam - lam_n * n)),
                       friction=float(friction), trailing_velocity=float(vel @ n),
                       tolerance=tolerance)
