"""The run file's writer lock (core/runfile.py): one writer of a run file at a time.

Two writers: a writer owns its file for its lifetime through an exclusive ``flock`` on
``PATH.writer.lock`` (taken by ``RunWriter.create`` / ``reopen``, released by ``close``, by
garbage collection or at exit; the kernel releases it when the process dies, so a killed writer
leaves no stuck lock, only a stale unlocked file that the next writer reuses). A second writer,
in another process, gets ``RunFileBusy`` naming the holder's pid; in the same process, the newer
writer takes the file over and the older one can no longer commit. Each commit also checks that
PATH is still the file this writer last wrote. Readers never take the lock.
"""

from __future__ import annotations

import atexit
import os
import socket
from pathlib import Path

from .config import ConfigError
from .outputs import cannot_write

try:
    import fcntl
except ImportError:  # Windows: no flock; a run's file is then not protected from a second writer
    fcntl = None


class RunFileBusy(ConfigError):
    """The run file is being written by another writer (another process, pid named when known,
    or a newer writer of this process)."""


def lock_path(path) -> Path:
    """The lock file of the run file at path, ``PATH.writer.lock`` (present while a writer
    holds it, or stale after a killed one: harmless, the next writer reuses it). Not
    ``PATH.lock``: tools/sweep.py holds an flock on that one around each task, and a second
    flock of one file through another descriptor fails even within one process."""
    path = Path(path)
    return path.with_name(path.name + ".writer.lock")


class WriterLock:
    """An exclusive ``flock`` on ``PATH.writer.lock``, held by one process; the kernel drops it
    when the process dies, however it dies."""

    def __init__(self, path: Path):
        self.path = lock_path(path)
        self.fd: int | None = None
        self.pid = os.getpid()
        self.owner = None  # a weak reference to the RunWriter that holds it

    def acquire(self, run_path: Path) -> WriterLock:
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0),
                             0o644)
            except OSError as e:
                raise cannot_write(run_path, e, "run file") from None
            if fcntl is None:
                break
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_holder(fd)
                os.close(fd)
                raise RunFileBusy(f"'{run_path}' is being written by another ringbox process"
                                  f"{holder}; wait for it to end or stop it, or write another "
                                  "file.") from None
            except OSError:
                break  # a file system without locks (some network mounts): go on unprotected
            # The last holder may have removed the file between our open and our flock: then
            # we hold a lock on a name nobody else will find. Only the current file counts.
            try:
                current = os.stat(self.path).st_ino
            except FileNotFoundError:
                current = None
            if current == os.fstat(fd).st_ino:
                break
            os.close(fd)
        try:  # who holds it, for the message of a second writer (a courtesy: may fail on a
            os.ftruncate(fd, 0)  # full disk)
            os.write(fd, f"{os.getpid()} {socket.gethostname()}\n".encode())
        except OSError:
            pass
        self.fd = fd
        return self

    def release(self) -> None:
        fd, self.fd = self.fd, None
        if fd is None or os.getpid() != self.pid:  # a forked child does not own its parent's
            return
        try:  # remove the file while still holding it, so no one locks a name being removed
            if os.stat(self.path).st_ino == os.fstat(fd).st_ino:
                os.unlink(self.path)
        except OSError:
            pass
        os.close(fd)


def _read_holder(fd: int) -> str:
    try:
        pid, host = os.pread(fd, 200, 0).decode().split()
        int(pid)
    except (OSError, ValueError, UnicodeDecodeError):
        return ""
    return f" (pid {pid}" + ("" if host == socket.gethostname() else f" on {host}") + ")"


# The locks this process holds, by the run file's real path. A second writer of a file in the
# same process takes the lock over from the first (which can then no longer commit).
_HELD: dict[str, WriterLock] = {}


def _key(path: Path) -> str:
    return os.path.realpath(path)


def held(path: Path) -> WriterLock | None:
    """The lock this process holds on the run file at path, if any."""
    return _HELD.get(_key(path))


def take_lock(path: Path) -> tuple[WriterLock, bool]:
    """The lock of path for a new writer of this process, and whether it was acquired now."""
    lock = _HELD.get(_key(path))
    if lock is not None and lock.fd is not None and lock.pid == os.getpid():
        return lock, False
    lock = WriterLock(path).acquire(path)
    _HELD[_key(path)] = lock
    return lock, True


def drop_lock(path: Path, lock: WriterLock) -> None:
    if _HELD.get(_key(path)) is lock:
        del _HELD[_key(path)]
    lock.release()


@atexit.register
def _release_all() -> None:
    """At a normal exit (sys.exit included), remove the lock files this process holds."""
    for key, lock in list(_HELD.items()):
        _HELD.pop(key, None)
        lock.release()
