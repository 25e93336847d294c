"""Planning problems: validated, frozen dataclasses, read from and written to TOML.

A :class:`Problem` can be built in Python or loaded with :func:`load_problem`; the TOML file is
a serialization of the same objects (:func:`dump_problem` writes it back). Every field is checked
when its dataclass is constructed, so a bad value never reaches CasADi: the error names the
field, the value and what is allowed, e.g.
``steps[k=4].apex_velocity = -0.2: must be > 0 [m/s]``. Steps are counted from k = 1, as in
the plan table and the paper (``steps[k=4]`` is the fourth ``[[steps]]`` table); the entries of
a vector keep their 0-based index (``initial_error.position[2]`` is z).

Each field's bounds and unit live in its ``metadata`` (one table, one loop), not in ad-hoc
checks.

The package splits by concept: :mod:`~phasewalk.problem.choices` (the enums),
:mod:`~phasewalk.problem.fields` (field metadata and validation),
:mod:`~phasewalk.problem.sections` (one dataclass per TOML table),
:mod:`~phasewalk.problem.document` (:class:`Problem`),
:mod:`~phasewalk.problem.serialization` (TOML ↔ dataclasses) and
:mod:`~phasewalk.problem.file_reference` (the Markdown key reference). Every name is importable
from ``phasewalk.problem``.
"""

from __future__ import annotations

# Every name of the module this package replaced stays importable from here, the private
# helpers included (tests/test_hostile.py writes TOML with _toml_text).
from phasewalk.exceptions import ProblemError as ProblemError
from phasewalk.problem.choices import (
    Adoption,
    ContactModel,
    EngineKind,
    Ground,
    HipReference,
    LatencyModel,
    ReplanStart,
    ReplanStrategy,
    ReplanTrigger,
    Stance,
)
from phasewalk.problem.document import _SKIP_IN_FILE as _SKIP_IN_FILE
from phasewalk.problem.document import Problem
from phasewalk.problem.fields import _check_number as _check_number
from phasewalk.problem.fields import _f as _f
from phasewalk.problem.fields import _range_text as _range_text
from phasewalk.problem.fields import _validate as _validate
from phasewalk.problem.file_reference import _attribute_docs as _attribute_docs
from phasewalk.problem.file_reference import _type_name as _type_name
from phasewalk.problem.file_reference import reference_table as reference_table
from phasewalk.problem.sections import (
    Control,
    InitialError,
    Physics,
    Planner,
    Push,
    Replanning,
    Robot,
    Robustness,
    Simulation,
    Step,
    Trajectory,
)
from phasewalk.problem.serialization import _build as _build
from phasewalk.problem.serialization import _check_urdf as _check_urdf
from phasewalk.problem.serialization import _convert as _convert
from phasewalk.problem.serialization import _toml_text as _toml_text
from phasewalk.problem.serialization import _toml_value as _toml_value
from phasewalk.problem.serialization import (
    dump_problem,
    load_problem,
    problem_from_dict,
    problem_to_dict,
)

__all__ = [
    "Control",
    "ContactModel",
    "EngineKind",
    "Ground",
    "Physics",
    "HipReference",
    "InitialError",
    "Planner",
    "Problem",
    "Push",
    "Adoption",
    "LatencyModel",
    "ReplanStart",
    "ReplanTrigger",
    "ReplanStrategy",
    "Replanning",
    "Robot",
    "Robustness",
    "Simulation",
    "Stance",
    "Step",
    "Trajectory",
    "dump_problem",
    "load_problem",
    "problem_from_dict",
    "problem_to_dict",
]
