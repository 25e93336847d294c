"""How ``phasewalk bench`` shows its rows: a narrow table, the ``--json`` file, ``--compare``.

The table groups rows by suite and by figure: each figure is printed once (wrapped to fit 100
columns), with its median and inter-quartile range, its target, and one line per baseline
("vs ...") with the baseline's median and the speed-up. Times carry their unit (s, ms or µs,
whichever reads best).
"""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path
from typing import Any

from phasewalk.bench.core import Row
from phasewalk.exceptions import PhasewalkError

__all__ = ["WIDTH", "compare_lines", "duration", "load_previous", "missed", "table", "to_json"]

WIDTH = 100
"""Widest line of the table [characters]."""


def duration(seconds: float | None) -> str:
    """A time with the unit that reads best: ``12.3 µs``, ``4.56 ms``, ``1.23 s``."""
    if seconds is None or not math.isfinite(seconds):
        return "-"
    if seconds < 1e-3:
        return f"{1e6 * seconds:.1f} µs"
    if seconds < 1.0:
        return f"{1e3 * seconds:.2f} ms"
    return f"{seconds:.2f} s"


def _wrap(text: str, indent: str) -> list[str]:
    return textwrap.wrap(text, WIDTH, initial_indent=indent, subsequent_indent=indent + "  ")


def table(rows: list[tuple[str, Row]]) -> str:
    """The rows as text, grouped by suite and figure, at most :data:`WIDTH` columns."""
    lines: list[str] = ["(vs: the baseline's median; N x = baseline / median, > 1 means faster "
                        "than the baseline)", ""]
    suite = figure = None
    for name, r in rows:
        if name != suite:
            suite, figure = name, None
            if len(lines) > 2:
                lines.append("")
            lines.append(name)
        if r.figure != figure:
            figure = r.figure
            lines += _wrap(r.figure, "  ")
            target = ""
            if r.target:
                target = f"   target {r.target}: " + {None: "-", True: "met",
                                                       False: "MISSED"}[r.met]
            lines.append(f"      median {duration(r.timing.median)} (IQR "
                         f"{duration(r.timing.spread)}, {r.timing.repeats} repeats){target}")
        if r.baseline:
            base = r.baseline_timing.median if r.baseline_timing else None
            speed = "" if r.speedup is None else f": {r.speedup:.2f}x"
            lines += _wrap(f"vs {r.baseline} {duration(base)}{speed}", "      ")
    return "\n".join(lines)


def missed(rows: list[tuple[str, Row]]) -> list[str]:
    """``suite: figure (target)`` of every row that misses its target."""
    return [f"{name}: {r.figure} (median {duration(r.timing.median)}, target {r.target})"
            for name, r in rows if r.met is False]


def to_json(rows: list[tuple[str, Row]]) -> str:
    """The ``--json`` file's text: one object per row, times in seconds."""
    data = [{"suite": name, "figure": r.figure, "median_s": r.timing.median,
             "q1_s": r.timing.q1, "q3_s": r.timing.q3, "repeats": r.timing.repeats,
             "baseline": r.baseline,
             "baseline_median_s": r.baseline_timing.median if r.baseline_timing else None,
             "speedup": r.speedup, "target": r.target, "target_s": r.target_s,
             "met": r.met} for name, r in rows]
    return json.dumps(data, indent=2)


def load_previous(path: str) -> dict[tuple[str, str, str], float]:
    """Medians [s] of an earlier ``--json`` file by (suite, figure, baseline).

    Raises:
        PhasewalkError: If the file cannot be read or is not a bench JSON file.
    """
    try:
        old: Any = json.loads(Path(path).read_text(encoding="utf-8"))
        return {(d["suite"], d["figure"], d["baseline"]): float(d["median_s"]) for d in old}
    except OSError as e:
        raise PhasewalkError(f"--compare {path!r}: cannot be read ({e.strerror})") from None
    except (ValueError, KeyError, TypeError) as e:
        raise PhasewalkError(f"--compare {path!r}: not a phasewalk bench JSON file "
                             f"({type(e).__name__}: {e})") from None


def compare_lines(path: str, before: dict[tuple[str, str, str], float],
                  rows: list[tuple[str, Row]]) -> list[str]:
    """Each figure's median beside the same figure's in an earlier file (ratio now / then)."""
    lines = [f"compared with {path} (ratio = now / then; < 1 is faster):"]
    for name, r in rows:
        then = before.get((name, r.figure, r.baseline))
        ratio = "new" if not then else f"{r.timing.median / then:.2f}"
        lines += _wrap(f"{ratio:>6}  {name}: {r.figure} [{r.baseline or '-'}]", "  ")
    return lines
