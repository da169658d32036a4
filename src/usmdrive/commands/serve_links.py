"""Links a serve session left behind: when ``--link`` or ``--control`` may replace one.

A server killed by a signal it cannot handle (SIGKILL) leaves its links, and the
kernel soon gives the pty number to another terminal or server: a host opening the
stale link then drives something unrelated. A restart may remove such a link, and
only such a link: a symlink this user owns, pointing into ``/dev/pts``, at a pty that
no live ``usmdrive`` process holds the master of (``tty-index`` of its descriptors in
``/proc/PID/fdinfo``). Any other file at the path is refused, as before.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

PTS_DIR = "/dev/pts/"


def _pty_servers(index: int) -> list[int]:
    """PIDs of live usmdrive processes (readable by this user) holding pty ``index``'s
    master."""
    servers = []
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmdline = Path(entry.path, "cmdline").read_bytes()
            if b"usmdrive" not in cmdline:
                continue
            for fdinfo in os.scandir(Path(entry.path, "fdinfo")):
                text = Path(fdinfo.path).read_text(encoding="ascii", errors="replace")
                if f"\ntty-index:\t{index}\n" in text:
                    servers.append(int(entry.name))
                    break
        except OSError:
            continue  # gone meanwhile, or not ours to read
    return servers


def stale_pty_link(path: str | os.PathLike[str]) -> str | None:
    """Why the existing ``path`` may be replaced, or None if it must be kept.

    Parameters
    ----------
    path : str or Path
        A ``--link`` or ``--control`` path that exists.

    Returns
    -------
    str or None
        A sentence for stderr when ``path`` is a symlink owned by this user into
        ``/dev/pts`` at a pty that no live usmdrive serves; None otherwise (including
        when that cannot be told).
    """
    try:
        info = os.lstat(path)
        if not stat.S_ISLNK(info.st_mode) or info.st_uid != os.getuid():
            return None
        target = os.readlink(path)
    except OSError:
        return None
    if not target.startswith(PTS_DIR) or not target[len(PTS_DIR) :].isdigit():
        return None
    index = int(target[len(PTS_DIR) :])
    if not os.path.lexists(target):
        return f"{path} pointed at {target}, which no longer exists"
    try:
        pty_owner = os.stat(target).st_uid
    except OSError:
        return None
    if pty_owner != os.getuid():
        return None  # another user's pty: their processes cannot be checked
    if _pty_servers(index):
        return None
    return f"{path} pointed at {target}, which no live usmdrive serves"


def replace_stale_link(path: str | os.PathLike[str] | None) -> str | None:
    """Remove ``path`` if :func:`stale_pty_link` allows it; returns the sentence why.

    Nothing happens when ``path`` is None, does not exist, or must be kept (the
    port's own check then refuses it).
    """
    try:
        before = os.lstat(path) if path is not None else None
    except OSError:
        return None
    if before is None:
        return None
    reason = stale_pty_link(path)
    if reason is None:
        return None
    try:
        # Still the link that was judged (a narrow race remains: unlink goes by name).
        now = os.lstat(path)
        if (now.st_ino, now.st_dev) != (before.st_ino, before.st_dev):
            return None
        os.unlink(path)
    except OSError:
        return None
    return f"{reason}: replacing the stale link"
