"""The problem files that ship with phasewalk (``problems/`` of a checkout, ``phasewalk/problems``
of a wheel), found without depending on the current folder."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from phasewalk.exceptions import PhasewalkError

__all__ = ["bundled_problem"]


def bundled_problem(name: str) -> Path:
    """Path of a bundled problem file, e.g. ``bundled_problem("push_recovery.toml")``.

    Raises:
        PhasewalkError: If this copy of phasewalk has no such file.
    """
    wheel = importlib.resources.files("phasewalk").joinpath("problems", name)
    if wheel.is_file():
        return Path(str(wheel))
    checkout = Path(__file__).resolve().parents[2] / "problems" / name
    if checkout.is_file():
        return checkout
    raise PhasewalkError(f"bundled problem {name!r}: not installed with this copy of phasewalk "
                         f"(looked in {Path(str(wheel)).parent} and {checkout.parent})")
