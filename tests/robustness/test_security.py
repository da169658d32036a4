"""Security of a served port: who may open it, what the link may touch, what input may do."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from tests.robustness.serve_process import errors, query

AUDIT_SCRIPT = Path(__file__).with_name("audit_commands.py")


def _owner_only(path: str) -> None:
    info = os.stat(path)
    assert stat.S_ISCHR(info.st_mode), path
    assert stat.S_IMODE(info.st_mode) == 0o600, f"{path}: mode {oct(info.st_mode)}"
    assert info.st_uid == os.getuid(), f"{path}: owned by uid {info.st_uid}"


def test_host_port_companions_and_link_are_owner_only(start_server, tmp_path) -> None:
    link = tmp_path / "usm"
    server = start_server("--clock", "virtual", "--link", str(link))
    _owner_only(server.port)
    for companion in server.companions:  # a control port, if the server announces one
        _owner_only(companion)
    info = os.lstat(link)
    assert stat.S_ISLNK(info.st_mode)
    assert os.readlink(link) == server.port
    assert info.st_uid == os.getuid()


def _refused(tmp_path: Path, link: Path) -> tuple[int, str]:
    done = subprocess.run([sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual",
                           "--link", str(link)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)
    return done.returncode, done.stderr


@pytest.mark.parametrize("kind", ["file", "directory", "symlink", "dangling symlink"])
def test_link_refuses_any_existing_path_and_leaves_it_as_it_was(tmp_path, kind) -> None:
    link, target = tmp_path / "usm", tmp_path / "target"
    if kind == "file":
        link.write_text("keep me")
    elif kind == "directory":
        link.mkdir()
    elif kind == "symlink":
        target.write_text("keep me too")
        link.symlink_to(target)
    else:
        link.symlink_to(target)  # target does not exist: following it would create it
    before = os.lstat(link)
    code, stderr = _refused(tmp_path, link)
    assert code != 0
    assert "exists" in stderr, stderr
    after = os.lstat(link)
    assert (after.st_ino, after.st_mode, after.st_mtime_ns) == \
        (before.st_ino, before.st_mode, before.st_mtime_ns)
    if kind == "dangling symlink":
        assert not target.exists(), "the link was followed"
    if kind == "file":
        assert link.read_text() == "keep me"


@pytest.mark.parametrize("replacement", ["same target", "file"])
def test_cleanup_removes_only_the_very_link_it_made(start_server, tmp_path,
                                                    replacement) -> None:
    link = tmp_path / "usm"
    server = start_server("--clock", "virtual", "--link", str(link))
    port = server.port
    os.unlink(link)
    if replacement == "same target":
        os.symlink(port, link)  # looks the same, but it is someone else's now
    else:
        link.write_text("someone else's file")
    assert server.stop() == 0
    assert os.path.lexists(link), "cleanup removed a path it did not create"
    if replacement == "file":
        assert link.read_text() == "someone else's file"


def test_link_is_removed_on_a_clean_stop(start_server, tmp_path) -> None:
    link = tmp_path / "usm"
    server = start_server("--clock", "virtual", "--link", str(link))
    assert server.stop() == 0
    assert not os.path.lexists(link)


def test_no_command_touches_the_filesystem_or_evaluates_input(tmp_path) -> None:
    # In a fresh interpreter: an audit hook cannot be removed again.
    done = subprocess.run([sys.executable, str(AUDIT_SCRIPT)], capture_output=True,
                          text=True, timeout=240, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    control = [e for e in report["events"] if e["pass"] == 0]
    assert {e["event"] for e in control} >= {"open", "compile"}, "the hook saw nothing"
    handled = [e for e in report["events"] if e["pass"] > 0]
    outside_imports = [e for e in handled if not e["import"]]
    assert outside_imports == [], outside_imports[:5]
    # After the warm-up pass not even a lazy import may open a file.
    assert [e for e in handled if e["pass"] == 2] == []
    assert report["lines"] > 1000  # every command, set and query, valid and hostile
    assert report["replies"] > 100  # the valid queries did answer
    assert not (tmp_path / "usm-pwned").exists()


def test_hostile_arguments_on_the_live_port_are_errors_not_actions(virtual_server) -> None:
    with virtual_server.host() as host:
        for line in ("FREQ __import__('os').system('id')", "LOAD:TORQ /etc/passwd",
                     "MODE %s%s%n", "*IDN? {0.__class__}", "SYST:STEP $(id)"):
            host.write(line.encode() + b"\n")
        queued = errors(host)
        assert len(queued) == 5 and all(code < 0 for code in queued), queued
        assert float(query(host, "LOAD:TORQ?")) == 0.0
        assert query(host, "MODE?") == query(host, "MODE?")
        assert query(host, "*IDN?").startswith("usmdrive,")


