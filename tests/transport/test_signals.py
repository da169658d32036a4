"""A serve loop in a subprocess stops cleanly on SIGTERM and SIGINT."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading

import pytest
import serial
from tests.stderr_file import StderrFile

from usmdrive.errors import UsageError
from usmdrive.transport import PtyPort, PtyServer, install_signal_handlers

SERVER_SCRIPT = textwrap.dedent("""
    import signal
    import sys
    import threading

    from usmdrive.transport import serve_pty

    if sys.argv[2] == "other-thread":
        # As with numpy's BLAS pool: a thread the kernel may hand the signal to,
        # here the only one, while the main thread sleeps in select.
        threading.Thread(target=threading.Event().wait, daemon=True).start()
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM, signal.SIGINT})


    class Idn:
        def __init__(self):
            self.partial = b""

        def feed(self, data):
            self.partial += data
            *lines, self.partial = self.partial.split(b"\\n")
            return b"".join(b"TINY,SERVER,0,1\\n" for line in lines if line == b"*IDN?")


    # No tick: nothing but the signal can wake the loop.
    stats = serve_pty(Idn(), link=sys.argv[1])
    sys.stderr.write(f"stopped after {stats.bytes_in} bytes in\\n")
""")


@pytest.mark.parametrize("receiver", ["main-thread", "other-thread"])
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_a_serving_subprocess_cleanly_and_removes_its_link(
    tmp_path, signum, receiver
) -> None:
    script = tmp_path / "tiny_server.py"
    script.write_text(SERVER_SCRIPT)
    link = tmp_path / "usm0"
    stderr = StderrFile()
    proc = subprocess.Popen(
        [sys.executable, str(script), str(link), receiver],
        stdout=subprocess.PIPE,
        stderr=stderr.handle,
        text=True,
    )
    try:
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/pts/")
        assert os.readlink(link) == path
        with serial.Serial(str(link), timeout=5) as host:
            host.write(b"*IDN?\n")
            assert host.readline() == b"TINY,SERVER,0,1\n"
        proc.send_signal(signum)
        out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        err = stderr.text()
        stderr.close()
    assert proc.returncode == 0, err
    assert "stopped after 6 bytes in" in err
    assert out == ""
    assert not os.path.lexists(link)


def test_handlers_are_restored_and_refused_off_the_main_thread() -> None:
    with PtyServer(PtyPort(), handler=_Silent()) as server:
        before = signal.getsignal(signal.SIGTERM)
        restore = install_signal_handlers(server)
        assert signal.getsignal(signal.SIGTERM) is not before
        restore()
        assert signal.getsignal(signal.SIGTERM) is before

        failures: list[BaseException] = []

        def off_main() -> None:
            try:
                install_signal_handlers(server)
            except UsageError as exc:
                failures.append(exc)

        worker = threading.Thread(target=off_main)
        worker.start()
        worker.join(timeout=10)
        assert len(failures) == 1
        assert signal.getsignal(signal.SIGTERM) is before


def test_signal_handler_stops_the_loop_in_process() -> None:
    with PtyServer(PtyPort(), handler=_Silent()) as server:
        restore = install_signal_handlers(server, [signal.SIGUSR1])
        try:
            os.kill(os.getpid(), signal.SIGUSR1)
            server.run()  # returns only because the handler called stop()
            assert server.stopping
        finally:
            restore()


class _Silent:
    def feed(self, data: bytes) -> bytes:
        return b""
