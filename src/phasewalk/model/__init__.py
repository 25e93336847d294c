"""Full-order robot model: symbolic dynamics, outputs, contact, impact, guard and IK."""

from phasewalk.model.biped import Biped, default_urdf, load_biped
from phasewalk.model.layout import (
    ACTUATED,
    BASE_POSITION,
    BIPED_FOOT,
    HIP_PITCH,
    HIP_ROLL,
    KNEE,
    PITCH,
    ROLL,
    YAW,
    BipedFrame,
    Foot,
    leg_slice,
)
from phasewalk.model.sources import (
    DynamicsSource,
    PinocchioCasadiSource,
    SourceKind,
    available_sources,
    make_source,
)
from phasewalk.model.spatial import SpatialAlgebraSource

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
    "Biped",
    "BipedFrame",
    "DynamicsSource",
    "Foot",
    "PinocchioCasadiSource",
    "SourceKind",
    "SpatialAlgebraSource",
    "available_sources",
    "default_urdf",
    "leg_slice",
    "load_biped",
    "make_source",
]
