"""Atomic file output: write beside the target under a temporary name, then rename over it, so a
reader (or an interrupted run) never sees a half-written file."""

from __future__ import annotations

import os
import shutil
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


def check_replaceable(folder: str, replaceable: frozenset[str], foreign_is: str) -> None:
    """Refuse in one line a ``folder`` that is a file, or an existing folder holding a name not in
    ``replaceable``, the message saying of that name ``which {foreign_is}``."""
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise PinstsError(f"cannot write into {folder}: it is a file")
    if os.path.isdir(folder):
        foreign = sorted(set(os.listdir(folder)) - replaceable)
        if foreign:
            raise PinstsError(
                f"cannot write into {folder}: it holds {foreign[0]!r}, which {foreign_is}; name a new or empty folder"
            )


def write_folder(folder: str | os.PathLike, files: dict[str, str], replaceable: frozenset[str]) -> list[str]:
    """Write the text ``files`` (name -> content, UTF-8) as the folder ``folder``, all or nothing.

    The files are written into a temporary folder beside ``folder``, which is then renamed to it. An
    existing ``folder`` is replaced only if it is empty or holds nothing but names in ``replaceable``
    (what an earlier run wrote): it is renamed aside, the new one renamed in, the old one removed; any
    other existing folder, or a file of that name, is refused. An OSError becomes a one-line
    PinstsError. Returns the paths written, in the order of ``files``.
    """
    folder = os.path.abspath(os.fspath(folder))
    check_replaceable(folder, replaceable, "pinsts did not write")
    parent = os.path.dirname(folder)
    try:
        tmp = tempfile.mkdtemp(prefix=".pinsts-", dir=parent)
    except OSError as e:
        raise PinstsError(f"cannot write {folder}: {e.strerror}") from None
    old = None
    try:
        for name, text in files.items():
            with open(os.path.join(tmp, name), "w", encoding="utf-8", newline="") as f:
                f.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp's folder is the owner's only
        if os.path.isdir(folder):
            old = tempfile.mkdtemp(prefix=".pinsts-old-", dir=parent)
            os.replace(folder, old)  # onto the empty folder just made
            try:
                os.replace(tmp, folder)
            except OSError:
                os.replace(old, folder)  # put the earlier one back
                raise
        else:
            os.replace(tmp, folder)
    except OSError as e:
        raise PinstsError(f"cannot write {folder}: {e.strerror}") from None
    finally:
        for leftover in (tmp, old):
            if leftover is not None and os.path.isdir(leftover):
                shutil.rmtree(leftover, ignore_errors=True)
    return [os.path.join(folder, name) for name in files]
