"""The pty port: raw 8N1 line settings, permissions, the stable link, descriptors."""

from __future__ import annotations

import os
import select
import stat
import termios

import pytest

from usmdrive.errors import UsmdriveError
from usmdrive.transport import LinkExistsError, PtyPort, TransportError, open_fds


def test_slave_is_owner_only_by_default() -> None:
    with PtyPort() as port:
        mode = os.stat(port.path).st_mode
        assert stat.S_ISCHR(mode)
        assert stat.S_IMODE(mode) == 0o600


def test_slave_mode_can_be_chosen() -> None:
    with PtyPort(mode=0o660) as port:
        assert stat.S_IMODE(os.stat(port.path).st_mode) == 0o660


def test_slave_line_settings_are_raw_8n1_115200_without_flow_control_or_echo() -> None:
    with PtyPort() as port:
        iflag, oflag, cflag, lflag, ispeed, ospeed, cc = termios.tcgetattr(port.slave_fd)
        assert ispeed == ospeed == termios.B115200
        assert cflag & termios.CSIZE == termios.CS8
        assert not cflag & (termios.PARENB | termios.CSTOPB | termios.CRTSCTS)
        assert not iflag & (
            termios.IXON
            | termios.IXOFF
            | termios.ICRNL
            | termios.INLCR
            | termios.IGNCR
            | termios.ISTRIP
        )
        assert not oflag & termios.OPOST
        assert not lflag & (termios.ECHO | termios.ICANON | termios.ISIG | termios.IEXTEN)
        assert cc[termios.VMIN] == 1


def test_unsupported_baud_rate_is_refused_without_leaking() -> None:
    before = open_fds()
    with pytest.raises(TransportError, match="baud"):
        PtyPort(baudrate=12345)
    assert open_fds() == before


def test_link_points_at_slave_and_is_removed_on_close(tmp_path) -> None:
    link = tmp_path / "usm0"
    with PtyPort(link=link) as port:
        assert link.is_symlink()
        assert os.readlink(link) == port.path
        assert os.path.samefile(link, port.path)
    assert not os.path.lexists(link)


def _make_file(p):
    p.write_text("keep me")


def _make_dir(p):
    p.mkdir()


def _make_symlink(p):
    (p.parent / "target").write_text("t")
    p.symlink_to(p.parent / "target")


def _make_dangling_symlink(p):
    p.symlink_to(p.parent / "nowhere")


@pytest.mark.parametrize("make", [_make_file, _make_dir, _make_symlink, _make_dangling_symlink])
def test_link_refuses_any_existing_path_and_leaves_it_alone(tmp_path, make) -> None:
    link = tmp_path / "usm0"
    make(link)
    before_stat = os.lstat(link)
    before_fds = open_fds()
    with pytest.raises(LinkExistsError, match="already exists") as info:
        PtyPort(link=link)
    assert isinstance(info.value, UsmdriveError)
    after = os.lstat(link)
    assert (after.st_ino, after.st_mode, after.st_mtime_ns) == (
        before_stat.st_ino,
        before_stat.st_mode,
        before_stat.st_mtime_ns,
    )
    assert open_fds() == before_fds


def test_link_in_missing_directory_is_a_transport_error(tmp_path) -> None:
    before = open_fds()
    with pytest.raises(TransportError, match="cannot create link"):
        PtyPort(link=tmp_path / "no" / "such" / "usm0")
    assert open_fds() == before


def test_link_replaced_by_someone_else_is_not_removed(tmp_path) -> None:
    link = tmp_path / "usm0"
    port = PtyPort(link=link)
    link.unlink()
    link.symlink_to(tmp_path / "elsewhere")
    port.close()
    assert link.is_symlink()
    assert os.readlink(link) == str(tmp_path / "elsewhere")


def test_link_recreated_with_same_target_is_not_removed(tmp_path) -> None:
    # Same readlink text, but not the link this port made: the original is moved
    # aside (so its inode stays taken) and a new link with the same target appears.
    link = tmp_path / "usm0"
    port = PtyPort(link=link)
    link.rename(tmp_path / "moved")
    link.symlink_to(port.path)
    port.close()
    assert link.is_symlink()
    assert (tmp_path / "moved").is_symlink()


def test_link_replaced_by_a_file_is_not_removed(tmp_path) -> None:
    link = tmp_path / "usm0"
    port = PtyPort(link=link)
    link.unlink()
    link.write_text("not a link")
    port.close()
    assert link.read_text() == "not a link"


def test_ports_release_every_descriptor() -> None:
    before = open_fds()
    for _ in range(25):
        with PtyPort():
            pass
    assert open_fds() == before


def test_close_is_idempotent_and_closed_port_refuses_use() -> None:
    port = PtyPort()
    port.close()
    port.close()
    assert port.closed
    with pytest.raises(TransportError, match="closed"):
        port.fileno()


def test_discard_to_host_drops_bytes_no_host_has_read() -> None:
    with PtyPort() as port:
        os.write(port.master_fd, b"stale reply\n")
        port.discard_to_host()
        fd = os.open(port.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            with pytest.raises(BlockingIOError):
                os.read(fd, 100)
            os.write(port.master_fd, b"fresh\n")
            ready, _, _ = select.select([fd], [], [], 5.0)  # the pty delivers asynchronously
            assert ready
            assert os.read(fd, 100) == b"fresh\n"
        finally:
            os.close(fd)
