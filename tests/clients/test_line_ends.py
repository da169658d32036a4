"""Line ends as terminals send them: LF, CR LF and a lone CR, through pyserial.

picocom's Enter and ``miniterm --eol CR`` send a lone CR; ``--eol CRLF`` and most
scripts CR LF; Unix tools LF. Against a live ``usmdrive serve --clock virtual``, each
gets its replies, and a CR LF pair is one line end (never an empty command, -102)
even when its CR and its LF arrive in separate reads.
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
import serial

from tests.robustness.serve_process import ServeProcess

#: long enough for the server to read the bytes written so far on their own, s
APART_S = 0.2
NO_ERROR = '0,"No error"'


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServeProcess]:
    server = ServeProcess(["--clock", "virtual"], tmp_path_factory.mktemp("line_ends"))
    try:
        yield server
    finally:
        code = server.stop()
        assert code == 0, server.stderr_text()


def _reply(host: serial.Serial) -> str:
    line = host.readline()
    assert line.endswith(b"\n"), f"no reply (got {line!r})"
    return line[:-1].decode("ascii")


@pytest.mark.parametrize("end", [b"\n", b"\r", b"\r\n"], ids=["LF", "CR", "CRLF"])
def test_each_line_end_runs_its_line(served: ServeProcess, end: bytes) -> None:
    with served.host() as host:
        host.write(b"*CLS" + end + b"FREQ 46000" + end + b"FREQ?" + end)
        assert float(_reply(host)) == pytest.approx(46000, abs=10)
        host.write(b"FREQ 47000" + end)
        host.write(b"FREQ?" + end)
        assert float(_reply(host)) == pytest.approx(47000, abs=10)
        host.write(b"*IDN?" + end)
        assert _reply(host).startswith("usmdrive,")
        host.write(b"SYST:ERR?" + end)
        assert _reply(host) == NO_ERROR  # no -102 for an empty command, no -101


def test_a_lone_cr_is_answered_without_waiting_for_more(served: ServeProcess) -> None:
    # A terminal user presses Enter once and waits: nothing else is coming.
    with served.host(timeout=5.0) as host:
        host.write(b"*CLS\rSYST:STEP 0.01\r")
        host.write(b"SYST:TIME?\r")
        time_s = float(_reply(host))
        host.write(b"SYST:STEP 0.01\rSYST:TIME?\r")
        assert float(_reply(host)) == pytest.approx(time_s + 0.01)
        host.write(b"SYST:ERR?\r")
        assert _reply(host) == NO_ERROR


def test_cr_and_lf_in_separate_reads_are_one_line_end(served: ServeProcess) -> None:
    with served.host() as host:
        host.write(b"*CLS\r\n")
        for frequency in (46500, 47500):
            host.write(f"FREQ {frequency}\r".encode("ascii"))
            time.sleep(APART_S)
            host.write(b"\n")
            time.sleep(APART_S)
            host.write(b"FREQ?\r")
            assert float(_reply(host)) == pytest.approx(frequency, abs=10)
            time.sleep(APART_S)
            host.write(b"\n")
        host.write(b"SYST:ERR:COUN?\r\n")
        assert int(_reply(host)) == 0
        host.write(b"SYST:ERR?\r")
        time.sleep(APART_S)
        host.write(b"\n")
        assert _reply(host) == NO_ERROR


def test_mixed_line_ends_in_one_write(served: ServeProcess) -> None:
    with served.host() as host:
        host.write(b"*CLS\rFREQ 46000\r\nFREQ?\nFREQ 47000\rFREQ?\r\n\r\nSYST:ERR?\r")
        assert [float(_reply(host)), float(_reply(host))] == pytest.approx([46000, 47000], abs=10)
        assert _reply(host) == NO_ERROR
