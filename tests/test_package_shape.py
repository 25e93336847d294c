"""Tests of the package's shape: no module is shadowed by a same-named attribute of its package."""

from __future__ import annotations

import importlib
import pkgutil
import sys
import types

import phasewalk

# Modules still shadowed by a same-named function that their package re-exports, so that
# ``phasewalk.trajectory.algorithm2`` is the function, not the module. Each is edited by another
# change in flight; rename the module (keeping the function's name) and drop its entry here.
SHADOWED_ALLOWED = {
    "phasewalk.trajectory.algorithm2": "the Algorithm 2 NLP; its module is being edited elsewhere",
    "phasewalk.trajectory.regenerate": "re-generation after a re-plan; edited elsewhere",
}

# Modules that need an optional dependency which a test machine may lack.
OPTIONAL = {"phasewalk.bench.tsid_peer": "tsid"}


def _all_modules() -> dict[str, types.ModuleType]:
    """Import every phasewalk submodule; return them by dotted name."""
    for info in pkgutil.walk_packages(phasewalk.__path__, "phasewalk."):
        try:
            importlib.import_module(info.name)
        except ModuleNotFoundError as e:
            if OPTIONAL.get(info.name) != e.name:
                raise
    return {name: mod for name, mod in sys.modules.items()
            if name.startswith("phasewalk.") and isinstance(mod, types.ModuleType)}


def _shadowed() -> dict[str, object]:
    """Each submodule whose package attribute of its own name is not the module itself."""
    found: dict[str, object] = {}
    for name, mod in sorted(_all_modules().items()):
        parent, _, leaf = name.rpartition(".")
        attr = getattr(sys.modules[parent], leaf, None)
        if attr is not mod:
            found[name] = attr
    return found


def test_every_module_is_its_packages_attribute() -> None:
    """After importing everything, ``package.module`` is the module for every phasewalk module."""
    new = {name: attr for name, attr in _shadowed().items() if name not in SHADOWED_ALLOWED}
    assert not new, "modules shadowed by a same-named package attribute (rename the module): " + \
        ", ".join(f"{name} is {type(attr).__name__} {getattr(attr, '__qualname__', attr)!r}"
                  for name, attr in new.items())


def test_walk_finds_the_known_shadowed_modules() -> None:
    """Every allow-listed module is still shadowed (a fixed one must leave the allow-list)."""
    shadowed = _shadowed()
    stale = sorted(set(SHADOWED_ALLOWED) - set(shadowed))
    assert not stale, f"no longer shadowed, remove from SHADOWED_ALLOWED: {stale}"
    assert callable(shadowed["phasewalk.trajectory.algorithm2"])
