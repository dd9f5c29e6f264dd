"""One writer per output: while a run writes an experiment folder or builds a library, it holds an
exclusive advisory lock (``fcntl.flock``) on a lock file beside what it writes, and a second run on
the same output refuses at once, before it reads or writes anything else (docs/usage.md).

The lock file holds the writer's pid (for the refusal's message) and is removed by its holder on
leaving; a run that was killed leaves it behind unlocked, and the next run takes it over. The kernel
releases a lock when its process ends, however it ends.
"""

from __future__ import annotations

import fcntl
import os
from contextlib import contextmanager

from ..errors import PinstsError

LOCK = ".lock"  # the lock file of an experiment folder (docs/file-formats.md)


def folder_lock(folder: str) -> str:
    """The lock file of an experiment folder: ``folder/.lock``."""
    return os.path.join(folder, LOCK)


def journal_lock(journal: str) -> str:
    """The lock file of a library's journal: ``OUTPUT.journal.lock``."""
    return os.fspath(journal) + ".lock"


def _holder(fd: int) -> str:
    """' (pid N)' from a held lock file, or '' while its holder has not written it yet."""
    text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    return f" (pid {text})" if text.isdigit() else ""


@contextmanager
def hold(path: str, name: str):
    """Hold the lock file ``path`` for the ``with``, or raise a one-line PinstsError naming ``name``
    (what the lock guards) if another process holds it. A lock file removed and made again by another
    run between this run's open and its lock is opened again (the lock is on the file now at ``path``)."""
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as e:
            raise PinstsError(f"cannot write {path}: {e.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fd)
            os.close(fd)
            raise PinstsError(
                f"{name} is being written by another pinsts run{holder}; wait for it or choose another --output"
            ) from None
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        try:
            os.unlink(path)  # still held: a run that opens it now locks a file no one else can find
        except FileNotFoundError:
            pass  # the folder was removed (a refused run cleans up a folder it made)
        os.close(fd)
