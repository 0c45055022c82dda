"""Atomic file output: write to a temporary file beside the target, then rename it into
place, so an interrupted run never leaves half a log, plot or table behind."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yields a temporary path to write; on success it replaces `path` (with the ordinary
    permissions a new file would get: mkstemp's are 0600), on failure it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    with atomic_output(path) as tmp:
        tmp.write_text(text, newline="")


def prepare_output_dir(path: str | os.PathLike, flag: str = "--out") -> Path:
    """Create an output directory before any long work (a simulation, a robot's motion), so
    a path that cannot be written fails at once with one line, not after the run.

    Raises UsageError naming the flag; an existing directory is fine (files are replaced)."""
    from tipdrake.errors import UsageError

    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{flag} {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=out, prefix=".write-test.", delete=True)
        probe.close()
    except OSError as e:
        raise UsageError(f"{flag} {out}: cannot write there ({e.strerror or e})") from None
    return out
