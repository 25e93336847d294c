"""Index layout of q and v, points of interest and the foot: names shared by the model modules.

See :mod:`phasewalk.model.biped` for the table of coordinates and the sign conventions.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from phasewalk.problem import Stance

__all__ = [
    "ACTUATED",
    "BASE_POSITION",
    "BIPED_FOOT",
    "HIP_PITCH",
    "HIP_ROLL",
    "KNEE",
    "PITCH",
    "ROLL",
    "YAW",
    "BipedFrame",
    "Foot",
    "leg_slice",
]

BASE_POSITION = slice(0, 3)
YAW, PITCH, ROLL = 3, 4, 5
HIP_ROLL, HIP_PITCH, KNEE = 0, 1, 2
ACTUATED = slice(6, 12)
LEG_START = {Stance.LEFT: 6, Stance.RIGHT: 9}
LEG_JOINTS = ("hip_roll", "hip_pitch", "knee")
"""Joint-name suffixes of each leg, in q order (the URDF names them ``<side>_<suffix>``)."""


def leg_slice(side: Stance) -> slice:
    """Indices in q and v of one leg's hip roll, hip pitch and knee."""
    return slice(LEG_START[side], LEG_START[side] + 3)


class BipedFrame(enum.Enum):
    """Points of interest; values are the Pinocchio frame names."""

    HIP = "trunk"
    """Trunk origin = hip midpoint (the paper's CoM approximation); its rotation is the trunk's."""
    LEFT_ANKLE = "left_ankle"
    """Left shank end (its rotation and angular velocity are the left shank's)."""
    RIGHT_ANKLE = "right_ankle"
    """Right shank end."""

    @classmethod
    def ankle(cls, side: Stance) -> BipedFrame:
        """The ankle frame of one leg."""
        return cls.LEFT_ANKLE if side is Stance.LEFT else cls.RIGHT_ANKLE


@dataclass(frozen=True, slots=True)
class Foot:
    """The flat foot under each ankle: a box sole whose bottom face holds the ankle point.

    In the Pinocchio model the foot is rigid with the shank (its mass is merged into the shank,
    so the controller knows it); the MuJoCo engine gives it ankle hinges.

    Attributes:
        length: Sagittal size of the support polygon, centred under the ankle [m].
        width: Lateral size of the support polygon, centred under the ankle [m].
        friction: Coulomb friction coefficient μ between foot and ground [-].
        thickness: Sole thickness; the sole spans 0 … thickness above the ankle point [m].
        mass: Foot mass [kg] (0 for the paper's massless foot).
    """

    length: float = 0.2
    width: float = 0.1
    friction: float = 0.8
    thickness: float = 0.01
    mass: float = 0.0

    @property
    def corners(self) -> tuple[tuple[float, float], ...]:
        """Sole corners (x, y) relative to the ankle, in the foot frame [m] (4)."""
        hx, hy = self.length / 2, self.width / 2
        return ((hx, hy), (hx, -hy), (-hx, hy), (-hx, -hy))


BIPED_FOOT = Foot(width=0.12, mass=0.3)
"""The foot of ``models/biped.urdf`` (see ``models/README.md``)."""
