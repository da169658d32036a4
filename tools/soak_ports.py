"""All ports of one ``usmdrive serve`` at once, for as long as asked (``tools/soak.py
--all-ports``).

The server runs with the virtual clock, a control port, an SLCAN adapter and a
telemetry log whose filesystem is "nearly full" (``RLIMIT_FSIZE``: the log fails part
way through, and must stop cleanly). Meanwhile, each on its own thread:

- the host floods numbered queries (``*ESE n;*ESE?``, every reply checked in order,
  a ``SYST:STEP`` now and then for measurement rows) and reconnects every few hundred
  lines;
- the control port gets seeded random bytes and valid commands (fault notes on stderr),
  and reconnects;
- the SLCAN port gets random bytes and valid SLCAN commands, and reconnects.

stderr is read by a thread (never an unread pipe). At the end each port must still
answer, the server must stop on SIGTERM with exit 0, and the log is accounted for:
every row offered is in the file, left out by the row budget, or counted as not
written after the write failure (all three figures announced by the server).
"""

from __future__ import annotations

import csv
import os
import re
import resource
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import serial

from usmdrive.telemetry import COLUMNS

#: control-port lines that are valid (the fault notes they cause go to stderr)
CONTROL_LINES = (
    b"FAULT:INJ SUPP:SAG,11.5",
    b"FAULT:CLE ALL",
    b"FAULT:LIST?",
    b"FAULT:INJ SENS:NACK,STAT",
    b"FAULT:COUN?",
    b"*IDN?",
    b"SYST:ERR?",
    b"FAULT:CLE SENS:NACK",
)
#: valid SLCAN commands (CR-terminated)
SLCAN_LINES = (b"V", b"N", b"S6", b"O", b"F", b"t12340011", b"C", b"Z1", b"Z0", b"")
#: host lines between two reconnects
HOST_LINES_PER_SESSION = 300


@dataclass
class PortRun:
    """What one port's thread did."""

    lines: int = 0
    bytes: int = 0
    reconnects: int = 0
    mismatches: int = 0
    failures: list[str] = field(default_factory=list)


def _limit_log(limit_bytes: int):
    def preexec() -> None:
        os.environ["PYTHONDONTWRITEBYTECODE"] = "1"  # only the log meets the limit
        _, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, hard))

    return preexec


def _footprint(pid: int) -> tuple[int, int]:
    fds = len(os.listdir(f"/proc/{pid}/fd"))
    with open(f"/proc/{pid}/status", encoding="ascii") as status:
        rss = next(int(line.split()[1]) for line in status if line.startswith("VmRSS:"))
    return fds, rss


def _drain(port: serial.Serial) -> int:
    waiting = port.in_waiting
    if not waiting:
        return 0
    try:
        return len(port.read(waiting))
    except serial.SerialException as exc:
        # Bytes counted waiting and gone at the read: replies to this client's previous
        # session, which the server discards once it sees that session's hang-up
        # (PROTOCOL.md section 1); under load it may see it after the reopen. pyserial
        # reports that as an error of its own; the port is fine.
        if "returned no data" in str(exc):
            return 0
        raise


def _host(path: str, stop: threading.Event, run: PortRun) -> None:
    """Numbered queries in sessions; every reply must be the number sent, in order."""
    number = 0
    while not stop.is_set():
        try:
            with serial.Serial(path, 115200, timeout=20, write_timeout=20) as host:
                for _ in range(HOST_LINES_PER_SESSION // 10):
                    batch = []
                    for _ in range(10):
                        batch.append(number % 256)
                        number += 1
                    lines = b"".join(f"*ESE {n};*ESE?\n".encode() for n in batch)
                    if number % 500 < 10:
                        lines += b"SYST:STEP 0.05\n"
                        run.lines += 1
                    host.write(lines)
                    run.lines += len(batch)
                    run.bytes += len(lines)
                    for expected in batch:
                        reply = host.readline()
                        if reply != f"{expected}\n".encode():
                            run.mismatches += 1
                            run.failures.append(f"host: {reply!r} for {expected}")
                            return
                    if stop.is_set():
                        return
        except (serial.SerialException, OSError) as exc:
            run.failures.append(f"host: {exc}")
            return
        run.reconnects += 1


def _babbler(
    path: str, valid: tuple[bytes, ...], end: bytes, seed: int, stop: threading.Event, run: PortRun
) -> None:
    """Random bytes and valid lines, read back and thrown away, with reconnects."""
    rng = np.random.default_rng(seed)
    while not stop.is_set():
        try:
            with serial.Serial(path, 115200, timeout=0, write_timeout=20) as port:
                for _ in range(int(rng.integers(20, 200))):
                    if rng.random() < 0.5:
                        chunk = rng.integers(
                            0, 256, int(rng.integers(1, 300)), dtype=np.uint8
                        ).tobytes()
                    else:
                        chunk = valid[int(rng.integers(len(valid)))] + end
                    port.write(chunk)
                    run.lines += 1
                    run.bytes += len(chunk)
                    _drain(port)
                    if stop.is_set():
                        break
                time.sleep(0.001)
                _drain(port)
        except (serial.SerialException, OSError) as exc:
            run.failures.append(f"{path}: {exc}")
            return
        run.reconnects += 1


def _answers(path: str, line: bytes, end: bytes, expect: bytes) -> bool:
    """Whether the port answers ``line`` with a reply line starting ``expect`` (any junk
    still queued from the fuzzing is skipped)."""
    with serial.Serial(path, 115200, timeout=0.5) as port:
        port.write(end + line + end)
        deadline = time.monotonic() + 5
        seen = b""
        while time.monotonic() < deadline:
            seen += port.read(4096)
            if any(reply.lstrip(b"\x07").startswith(expect) for reply in seen.split(end)):
                return True
    return False


def _log_accounts(log: Path, stderr: str) -> dict[str, object]:
    """The log file against the figures the server announced at exit."""
    data = log.read_bytes()
    with open(log, newline="", encoding="ascii") as handle:
        rows = list(csv.reader(handle))
    body = rows[1:]
    whole = (
        data.endswith(b"\r\n")
        and tuple(rows[0]) == COLUMNS
        and all(len(row) == len(COLUMNS) for row in body)
    )
    data_rows = sum(row[2] in ("cmd", "meas") for row in body)
    found = re.search(
        r"log .*?: (\d+) rows offered, (\d+) rows written, (\d+) left out by "
        r"the row budget(?:, (\d+) not written)?",
        stderr,
    )
    if found is None:
        return {"valid_csv": whole, "rows_in_file": len(body), "figures": None, "lost": None}
    offered, written, skipped, not_written = (int(x or 0) for x in found.groups())
    return {
        "valid_csv": whole,
        "bytes": len(data),
        "rows_in_file": len(body),
        "offered": offered,
        "written": written,
        "skipped_by_budget": skipped,
        "not_written_after_failure": not_written,
        "failure_announced": stderr.count("the log stops here"),
        "lost": offered - data_rows - skipped - not_written,
        "written_matches_file": written == len(body),
    }


def all_ports(
    seconds: float, workdir: Path, *, seed: int = 6, log_limit_kib: int = 256
) -> dict[str, object]:
    """Soak every port of one server for ``seconds``; the figures as a dict."""
    log = workdir / "soak.csv"
    control = workdir / "soak-control"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "usmdrive",
            "serve",
            "--clock",
            "virtual",
            "--can",
            "slcan",
            "--control",
            str(control),
            "--log",
            str(log),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=workdir,
        preexec_fn=_limit_log(log_limit_kib * 1024),
    )
    assert proc.stdout is not None and proc.stderr is not None
    err_chunks: list[bytes] = []
    reader = threading.Thread(
        target=lambda: err_chunks.extend(iter(lambda: proc.stderr.read1(65536), b"")), daemon=True
    )  # type: ignore[union-attr]
    reader.start()
    host_path = proc.stdout.readline().decode().strip()
    slcan_path = proc.stdout.readline().decode().strip()
    stop = threading.Event()
    runs = {"host": PortRun(), "control": PortRun(), "slcan": PortRun()}
    threads = [
        threading.Thread(target=_host, args=(host_path, stop, runs["host"])),
        threading.Thread(
            target=_babbler, args=(str(control), CONTROL_LINES, b"\n", seed, stop, runs["control"])
        ),
        threading.Thread(
            target=_babbler, args=(slcan_path, SLCAN_LINES, b"\r", seed + 1, stop, runs["slcan"])
        ),
    ]
    time.sleep(0.5)
    start_fp = _footprint(proc.pid)
    samples = [start_fp]
    for thread in threads:
        thread.start()
    deadline = time.monotonic() + seconds
    crashed = False
    while time.monotonic() < deadline:
        time.sleep(min(1.0, max(0.0, deadline - time.monotonic())))
        if proc.poll() is not None:
            crashed = True
            break
        samples.append(_footprint(proc.pid))
    stop.set()
    for thread in threads:
        thread.join(timeout=60)
    alive = proc.poll() is None
    answering = {}
    if alive:
        time.sleep(0.5)  # the reconnects' last hang-ups handled
        end_fp = _footprint(proc.pid)
        answering = {
            "host": _answers(host_path, b"*ESE 7;*ESE?", b"\n", b"7"),
            "control": _answers(str(control), b"*IDN?", b"\n", b"usmdrive,"),
            "slcan": _answers(slcan_path, b"V", b"\r", b"V"),
        }
        proc.terminate()
    else:
        end_fp = samples[-1]
    try:
        code = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
    reader.join(timeout=10)
    proc.stdout.close()
    proc.stderr.close()
    stderr = b"".join(err_chunks).decode("utf-8", "replace")
    return {
        "seconds": seconds,
        "exit_code": code,
        "crashes": int(crashed or not alive or code != 0),
        "answering_at_end": answering,
        "fds": {"start": start_fp[0], "end": end_fp[0], "max": max(s[0] for s in samples)},
        "rss_kib": {"start": start_fp[1], "end": end_fp[1], "max": max(s[1] for s in samples)},
        "ports": {name: vars(run) for name, run in runs.items()},
        "log": _log_accounts(log, stderr),
        "log_limit_kib": log_limit_kib,
        "stderr_bytes": len(stderr),
        "stderr_tail": stderr.splitlines()[-3:],
    }
