"""The inotify close watch on a pty slave."""

from __future__ import annotations

import os

import pytest

from usmdrive.transport import CloseWatch, PtyPort, TransportError, open_fds


def test_closes_by_any_process_are_counted_and_opens_are_not() -> None:
    with PtyPort() as port:
        watch = CloseWatch(port.path)
        try:
            assert watch.drain() == 0
            fd = os.open(port.path, os.O_RDWR | os.O_NOCTTY)
            assert watch.drain() == 0  # an open is not a close
            os.close(fd)
            assert watch.drain() == 1
            assert watch.drain() == 0  # taken
            for _ in range(3):
                os.close(os.open(port.path, os.O_RDONLY | os.O_NOCTTY))
            assert watch.drain() >= 1  # "at least one": the kernel may merge them
        finally:
            watch.close()
            watch.close()
        with pytest.raises(TransportError, match="closed"):
            watch.fileno()


def test_a_missing_path_is_a_transport_error_without_a_leak() -> None:
    before = open_fds()
    with pytest.raises(TransportError, match="cannot watch"):
        CloseWatch("/dev/pts/does-not-exist")
    assert open_fds() == before
