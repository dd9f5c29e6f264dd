"""Atomic file output: write beside the target under a temporary name, then rename over it, so a
reader (or an interrupted run) never sees a half-written file."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable

from .errors import PinstsError


def write_atomic(path: str | os.PathLike, write: Callable[[str], None], suffix: str = "") -> str:
    """Call ``write(tmp)`` on a temporary path in ``path``'s folder, then rename it to ``path``.

    The file gets the usual permissions (0666 less the umask). ``suffix`` is the temporary name's
    ending (numpy appends '.npz' to names without it). An OSError becomes a one-line PinstsError.
    Returns the path.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=".pinsts-", suffix=suffix, dir=folder)
    except OSError as e:
        raise PinstsError(f"cannot write {path}: {e.strerror}") from None
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as e:
        raise PinstsError(f"cannot write {path}: {e.strerror}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_text(path: str | os.PathLike, text: str) -> str:
    """Write ``text`` (UTF-8) to ``path`` atomically."""

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)

    return write_atomic(path, write)
