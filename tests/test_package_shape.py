"""Tests of the package's shape: no module is shadowed by a same-named attribute of its package."""

from __future__ import annotations

import importlib
import pkgutil
import sys
import types

import phasewalk

# Modules still shadowed by a same-named function that their package re-exports (so that
# ``package.name`` is the function, not the module), each with why; rename the module (keeping
# the function's name) and drop its entry here. None left since session 7.
SHADOWED_ALLOWED: dict[str, str] = {}

# Modules that need an optional dependency which a test machine may lack.
OPTIONAL = {"phasewalk.bench.tsid_peer": "tsid"}


def _all_modules(package: types.ModuleType = phasewalk) -> dict[str, types.ModuleType]:
    """Import every submodule of a package; return them by dotted name."""
    prefix = package.__name__ + "."
    for info in pkgutil.walk_packages(package.__path__, prefix):
        try:
            importlib.import_module(info.name)
        except ModuleNotFoundError as e:
            if OPTIONAL.get(info.name) != e.name:
                raise
    return {name: mod for name, mod in sys.modules.items()
            if name.startswith(prefix) and isinstance(mod, types.ModuleType)}


def _shadowed(package: types.ModuleType = phasewalk) -> dict[str, object]:
    """Each submodule whose package attribute of its own name is not the module itself."""
    found: dict[str, object] = {}
    for name, mod in sorted(_all_modules(package).items()):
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


def test_walk_finds_the_known_shadowed_modules(tmp_path, monkeypatch) -> None:
    """Every allow-listed module is still shadowed (a fixed one must leave the allow-list),
    and the walk finds a shadowed module: a package that re-exports its module ``solve``'s
    function ``solve`` (and not its module ``other``, whose function has another name)."""
    shadowed = _shadowed()
    stale = sorted(set(SHADOWED_ALLOWED) - set(shadowed))
    assert not stale, f"no longer shadowed, remove from SHADOWED_ALLOWED: {stale}"
    pkg = tmp_path / "shadow_probe"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from shadow_probe.solve import solve\n"
                                     "from shadow_probe.other import run\n")
    (pkg / "solve.py").write_text("def solve() -> None:\n    pass\n")
    (pkg / "other.py").write_text("def run() -> None:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        probe = _shadowed(importlib.import_module("shadow_probe"))
    finally:
        for name in [n for n in sys.modules if n.split(".")[0] == "shadow_probe"]:
            del sys.modules[name]
    assert list(probe) == ["shadow_probe.solve"] and callable(probe["shadow_probe.solve"])
