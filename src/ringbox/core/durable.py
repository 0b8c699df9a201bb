"""Durable file writes, for the run file (core/runfile.py): space reserved before a file is
written, fsynced, published by ``os.replace`` and a directory fsync.

A full disk: HDF5 must never see a failed write. A write that fails inside HDF5 leaves the file
open in the library (its close fails too), and HDF5 tries to close it again when the process
exits, which crashes the interpreter (a segfault, exit 139), and did at each commit of a run on
a full disk. So a commit first reserves, for ``PATH.tmp``, the file's size plus a bound on what
the commit adds (``RunWriter.commit_bound``: its payload plus HDF5's overheads) with
``posix_fallocate`` (``copy_reserved``); a disk without that room fails there, with a plain
``OSError`` before anything is copied, and HDF5's writes all land in space already allocated (it
truncates the file to its real end on close). A new file is built in memory and written with
plain writes (``write_new``), for the same reason. (Where ``posix_fallocate`` does not exist,
macOS and Windows, the free space is checked instead; on copy-on-write file systems, ZFS, an
allocation is a strong hint rather than a guarantee.)
"""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path

COPY_BUFFER = 1 << 20


def fsync_path(path: Path, directory: bool = False) -> None:
    if directory and os.name == "nt":
        return  # directories cannot be opened for fsync on Windows
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def remove(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError:
        pass  # a tmp that cannot be removed is overwritten by the next commit


def reserve(fd: int, size: int, path: Path) -> None:
    """Allocate ``size`` bytes for the file open at fd now, so that writes within them cannot fail
    for want of space later (OSError ENOSPC here instead)."""
    if hasattr(os, "posix_fallocate"):
        try:
            os.posix_fallocate(fd, 0, size)
            return
        except OSError as e:
            if e.errno not in (errno.EINVAL, errno.EOPNOTSUPP, errno.ENOSYS):
                raise
    # No allocation to be had: at least make sure the room is there now.
    if shutil.disk_usage(path.parent).free < size:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))


def copy_reserved(src: Path, tmp: Path, size: int) -> None:
    """src's bytes into tmp, in ``size`` bytes reserved first (the rest zeros, which HDF5
    ignores: the file's end is in its superblock, and it truncates the file to it on close)."""
    with open(tmp, "w+b") as dst:
        reserve(dst.fileno(), size, tmp)
        with open(src, "rb") as f:
            shutil.copyfileobj(f, dst, COPY_BUFFER)


def write_new(tmp: Path, data) -> None:
    """A new file at tmp holding ``data``, fsynced (plain writes: a failure is a clean OSError)."""
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def publish(tmp: Path, path: Path) -> None:
    os.replace(tmp, path)
    fsync_path(path.parent, directory=True)


def identity(path: Path) -> tuple | None:
    """What changes whenever the file at path is replaced or modified."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns
