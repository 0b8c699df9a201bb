"""Output paths, checked before any work: a file that cannot be written is found in an instant,
not after the run (or the benchmark) it would have recorded.

``check_writable(path, what)`` raises ``ConfigError`` (one sentence) unless a file can be
written at ``path``: it is not a directory, its directory exists, and a real attempt to create
(then remove) it, or to open an existing one for writing without changing it, succeeds. A real
attempt, not ``os.access``: root passes every permission test, and a read-only mount, ``/proc``
or a name too long for the file system only show themselves when a file is made.
"""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from .config import ConfigError


def cannot_write(path, e: OSError, what: str = "output") -> ConfigError:
    """The sentence for an OSError met while creating ``path`` (or a file beside it)."""
    path = Path(path)
    parent = path.parent
    reasons = {
        errno.ENAMETOOLONG: f"its name is too long for the file system ({len(path.name)} "
                            "characters)",
        errno.EROFS: f"'{parent}' is on a read-only file system",
        errno.EACCES: f"no permission to create files in '{parent}'",
        errno.EPERM: f"no permission to create files in '{parent}'",
        errno.ENOSPC: "no space left on the device",
        errno.EDQUOT: "the disk quota is exceeded",
        errno.ENOTDIR: f"'{parent}' is not a directory",
        errno.EISDIR: f"'{e.filename or path}' is a directory",
    }
    reason = reasons.get(e.errno, f"files cannot be created in '{parent}' "
                                  f"({e.strerror or e})")
    return ConfigError(f"Cannot write the {what} '{path}': {reason}.")


def file_kind(path, what: str = "output") -> str | None:
    """"dir", "file" (a regular file), "other" (a device, a pipe, a socket) or None; ConfigError
    when the name cannot even be looked up (too long, a loop of links, a parent that is a file)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    except OSError as e:
        raise cannot_write(path, e, what) from None
    if stat.S_ISDIR(st.st_mode):
        return "dir"
    return "file" if stat.S_ISREG(st.st_mode) else "other"


def check_writable(path, what: str = "output", *, overwrite: bool = True) -> Path:
    """``path`` as a Path if a file can be written there, else ConfigError (or FileExistsError,
    "The WHAT 'PATH' exists", when it exists and ``overwrite`` is false). Leaves nothing behind."""
    path = Path(path)
    kind = file_kind(path, what)
    if kind == "dir":
        raise ConfigError(f"The {what} '{path}' is a directory; give a file name.")
    if kind == "other":  # /dev/null, a pipe: replacing it (as root) or blocking on it is wrong
        raise ConfigError(f"The {what} '{path}' is not a regular file; give a file name.")
    parent_kind = file_kind(path.parent, what)
    if parent_kind is None:
        raise ConfigError(f"The directory of the {what} '{path}' does not exist.")
    if parent_kind != "dir":
        raise ConfigError(f"The {what} '{path}' cannot be written: '{path.parent}' is not a "
                          "directory.")
    if kind == "file":
        if not overwrite:
            raise FileExistsError(f"The {what} '{path}' exists")
        try:  # open for writing without truncating: the file stays as it is
            os.close(os.open(path, os.O_WRONLY))
        except OSError as e:
            raise ConfigError(f"Cannot write the {what} '{path}': "
                              f"{(e.strerror or str(e)).lower()}.") from None
        return path
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:  # made in the meantime by someone else: not ours to remove
        return path
    except OSError as e:
        raise cannot_write(path, e, what) from None
    os.close(fd)
    os.unlink(path)
    return path
