"""``usmdrive host``: the prompt loop with a script piped in, against a drive double."""

from __future__ import annotations

import argparse
import io

from tests.fuzz.live import LiveDrive

from usmdrive.commands import host_cmd
from usmdrive.host import DriveClient


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="usmdrive host")
    host_cmd.add_arguments(parser)
    return parser.parse_args(argv)


def test_piped_script_prints_replies_and_queued_errors_until_quit(
    drive_on_pty, monkeypatch, capsys
) -> None:
    path, double = drive_on_pty(
        {"*IDN?": "ACME,USM,1,2", "FREQ?": "47500"}, {"FREQ 70000": (-222, "Data out of range")}
    )
    script = "*IDN?\n\nFREQ 70000\nFREQ?;NOPE?\nquit\nMEAS:SPE?\n"
    monkeypatch.setattr("sys.stdin", io.StringIO(script))
    assert host_cmd.run(_parse([path, "--timeout", "2"])) == 0
    out, err = capsys.readouterr()
    assert out.splitlines() == ["ACME,USM,1,2", "47500"]
    assert err.splitlines() == ['error -222,"Data out of range"', 'error -113,"Undefined header"']
    assert "MEAS:SPE?" not in double.commands  # nothing after quit is sent
    assert "usmdrive>" not in out  # no prompt when stdin is not a terminal


def test_end_of_input_exits_cleanly(drive_on_pty, monkeypatch, capsys) -> None:
    path, _ = drive_on_pty({"*OPC?": "1"})
    monkeypatch.setattr("sys.stdin", io.StringIO("*OPC?\r\n"))
    assert host_cmd.run(_parse([path])) == 0
    assert capsys.readouterr().out == "1\n"


class _Recovering(io.StringIO):
    """Typed lines; the hung drive double recovers before the second line is read."""

    def __init__(self, text: str, double) -> None:
        super().__init__(text)
        self.double = double
        self.read = 0

    def readline(self, *args) -> str:  # type: ignore[override]
        self.read += 1
        if self.read == 2:
            self.double.muted = False
        return super().readline(*args)


def test_timeout_is_reported_and_the_session_goes_on(drive_on_pty) -> None:
    path, double = drive_on_pty({"*OPC?": "1"})
    out, err = io.StringIO(), io.StringIO()
    with DriveClient(path, timeout=0.2, resync_timeout=0.3) as drive:
        status = host_cmd.session(
            drive, _Recovering("MUTE\n*OPC?\n", double), out, err, interactive=False
        )
    assert status == 0
    assert err.getvalue().startswith("timeout: no reply to 'MUTE'")
    assert out.getvalue() == "1\n"
    # After the timeout the client resynchronised with a marker before the next line.
    assert any(c.startswith(":SYST:ECHO? ") for c in double.commands)


def test_a_drive_that_stays_hung_gets_no_line_sent(drive_on_pty) -> None:
    path, double = drive_on_pty({"*OPC?": "1"})
    out, err = io.StringIO(), io.StringIO()
    with DriveClient(path, timeout=0.2, resync_timeout=0.3) as drive:
        host_cmd.session(drive, io.StringIO("MUTE\n*OPC?\n"), out, err, interactive=False)
    assert out.getvalue() == ""
    assert "could not resynchronise" in err.getvalue()
    assert "*OPC?" not in double.commands  # nothing is sent while out of step


def test_missing_params_file_exits_2_with_one_line(tmp_path) -> None:
    import subprocess
    import sys

    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "usmdrive",
            "host",
            "loop://",
            "--params",
            str(tmp_path / "missing.toml"),
        ],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
        timeout=60,
    )
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1
    assert "missing.toml" in done.stderr and "no such parameter file" in done.stderr


def test_query_that_got_no_reply_and_no_error_is_flagged(drive_on_pty) -> None:
    path, _ = drive_on_pty({"SILENT?": None})
    out, err = io.StringIO(), io.StringIO()
    with DriveClient(path) as drive:
        host_cmd.session(drive, io.StringIO("SILENT?\n"), out, err, interactive=False)
    assert out.getvalue() == ""
    assert err.getvalue() == "warning: 1 of 1 queries got no reply and no error was queued\n"


def test_history_is_written_only_to_the_given_file(tmp_path) -> None:
    history = tmp_path / "history"
    with host_cmd._line_history(str(history), interactive=True):
        import readline

        readline.add_history("*IDN?")
    assert "*IDN?" in history.read_text()
    with host_cmd._line_history(None, interactive=True):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["history"]


def test_parser_takes_port_timeout_and_history() -> None:
    args = _parse(["/dev/pts/9", "--timeout", "0.5", "--history", "~/.usm_history"])
    assert (args.port, args.timeout, args.history) == ("/dev/pts/9", 0.5, "~/.usm_history")
    assert _parse(["loop://"]).history is None


class _Interrupted:
    """A drive whose first exchange is interrupted by Ctrl-C (a person giving up)."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def exchange(self, line: str):
        from usmdrive.host import Exchange

        self.lines.append(line)
        if len(self.lines) == 1:
            raise KeyboardInterrupt
        return Exchange(queries=1, message="1", replies=["1"])


def test_ctrl_c_while_waiting_cancels_that_line_and_the_session_goes_on() -> None:
    drive = _Interrupted()
    out, err = io.StringIO(), io.StringIO()
    status = host_cmd.session(
        drive,
        io.StringIO("SYST:STEP 60\n*OPC?\n"),
        out,
        err,  # type: ignore[arg-type]
        interactive=False,
    )
    assert status == 0
    assert err.getvalue() == "cancelled\n"
    assert out.getvalue() == "1\n"
    assert drive.lines == ["SYST:STEP 60", "*OPC?"]


def test_a_line_joined_to_a_stale_half_is_flagged(tmp_path) -> None:
    live = LiveDrive(tmp_path)
    try:
        live.send(b"MEAS:SPE?;")  # a departed host's half line, as the emulator holds it
        out, err = io.StringIO(), io.StringIO()
        drive = DriveClient.over(live.serial)
        host_cmd.session(drive, io.StringIO("FREQ?\n"), out, err, interactive=False)
        assert out.getvalue().startswith("0.0;47505.9")
        assert err.getvalue() == (
            "warning: 2 replies to 1 queries: the line ran joined to another"
            " (a departed host's half line, PROTOCOL.md 1)\n"
        )
    finally:
        live.close()
