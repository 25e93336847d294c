"""Atomic output files: write to a temporary file beside the target, then rename.

A run that fails or is interrupted never leaves a half-written problem, JSON result or
recording behind: the target either keeps its old content or gets the complete new one.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from phasewalk.exceptions import PhasewalkError

__all__ = ["atomic_path", "check_writable", "write_text_atomic"]


@contextmanager
def atomic_path(target: str | os.PathLike[str], what: str = "output path",
                mode: int = 0o644) -> Iterator[Path]:
    """A temporary path beside ``target``, renamed onto it when the block succeeds.

    Args:
        target: The file to produce; its folder is created if needed.
        what: How error messages name the target (e.g. ``"recording path"``).
        mode: Permissions of the finished file.

    Raises:
        PhasewalkError: If the folder or the temporary file cannot be created.
    """
    out = Path(target)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
        os.close(fd)
    except OSError as e:
        raise PhasewalkError(f"{what} {str(out)!r}: cannot be written ({e.strerror})") from None
    try:
        yield Path(tmp)
        os.chmod(tmp, mode)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(target: str | os.PathLike[str], text: str,
                      what: str = "output path") -> None:
    """Write ``text`` (UTF-8) to ``target`` atomically."""
    with atomic_path(target, what) as tmp:
        tmp.write_text(text, encoding="utf-8")


def check_writable(path: Path, option: str) -> None:
    """Fail now, not after long work, when an output file cannot be written at ``path``.

    Args:
        path: The output file; its folder is created if needed.
        option: How the error names it (e.g. ``"--out"``).

    Raises:
        PhasewalkError: If ``path`` is a folder or its folder cannot hold a new file.
    """
    if path.exists() and not path.is_file():
        raise PhasewalkError(f"{option} {str(path)!r}: exists and is not a file"
                             + (" (give a file name)" if path.is_dir() else ""))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        os.unlink(tmp)
    except OSError as e:
        raise PhasewalkError(f"{option} {str(path)!r}: cannot be written ({e.strerror})") from None
