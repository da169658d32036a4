"""``usmdrive serve``: the drive controller on a virtual serial port."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from usmdrive import jit, params
from usmdrive.commands.serve_links import replace_stale_link
from usmdrive.diagnostics import Diagnostics, DiagnosticStream
from usmdrive.errors import UsageError
from usmdrive.protocol import Interpreter
from usmdrive.protocol.framer import Frame, FrameKind
from usmdrive.sim import ClockKind, Engine, Fidelity
from usmdrive.sim.engine_thread import EngineThread
from usmdrive.sim.scenario import load_scenario
from usmdrive.sim.shared import SharedEngine, SnapshotInstrument
from usmdrive.telemetry import FLUSH_S, TelemetryLog

if TYPE_CHECKING:
    from usmdrive.bench.can import CanBench
    from usmdrive.faults.line import FaultyLine
    from usmdrive.transport import PtyServer, Tick

HELP = "serve the emulated drive controller on a pty (port path on stdout's first line)"


#: device error: the telemetry log's write failed and the log stopped (PROTOCOL.md 8.3)
LOG_WRITE_FAILED = 120
#: device error: a SYST:STEP was cut short because the server is stopping
STEP_CUT_SHORT = 121


def _frame_logger(log: list[TelemetryLog], engine: Engine) -> Callable[[Frame], None]:
    """Record every line the host sends in the telemetry log (once it exists), as the
    interpreter frames it."""

    def record(frame: Frame) -> None:
        if log:
            text = frame.text if frame.kind is FrameKind.LINE else f"<{frame.kind.name}>"
            log[0].command(engine.time_s, text)

    return record


def _guarded(run_due, post_error: Callable[[int, str], None], note: Callable[[str], object]):
    """The engine's time slice, kept from taking the port down with it.

    A model failure is reported once on stderr and as device error 100 on the port;
    the server keeps answering (the engine state is what it was before the step).
    """
    failed: set[str] = set()

    def tick() -> float:
        try:
            return run_due()
        except Exception as exc:  # the port must outlive a model bug
            kind = type(exc).__name__
            if kind not in failed:
                failed.add(kind)
                note(f"usmdrive: engine step failed: {kind}: {exc}")
                post_error(100, "Internal firmware error")
            return 0.01

    return tick


def _flushing(tick: Tick | None, log: list[TelemetryLog]) -> Tick:
    """The loop's tick with the log's wall-clock flush added (a virtual clock has no
    other tick: without this an idle host would leave rows unwritten)."""

    def tick_and_flush() -> float:
        delay = tick() if tick is not None else FLUSH_S
        return min(delay, log[0].flush_due()) if log else delay

    return tick_and_flush


def _one_step(engine: Engine) -> float:
    """Run the engine's next step if it is due; the wall seconds until the one after.

    One step per hold of the engine, so that a command waits for one step at most."""
    engine.run_due(0.0)
    assert engine.clock is not None
    return engine.clock.wait_s(engine.time_s)


def _stop(host_port: list[PtyServer]) -> None:
    """End the serving loop (the engine thread failed beyond what a tick survives)."""
    if host_port:
        host_port[0].stop()


def _attach_can(spec: str, engine: Engine) -> tuple[CanBench, PtyServer | None]:
    from usmdrive.bench.can import attach_can  # cantools only when --can is given

    return attach_can(spec, engine)


def _stop_steps_with(engine: Engine, server: PtyServer, interpreter: Interpreter) -> None:
    """A stop signal during a long ``SYST:STEP`` ends the step, then the server.

    The engine asks only while a step has periods left, so a True answer cuts one short:
    device error :data:`STEP_CUT_SHORT` goes on the queue at once, before any reply a
    later command of the line gives.
    """

    def interrupted() -> bool:
        if server.stopping:
            interpreter.push_device_error(STEP_CUT_SHORT, "Step cut short by shutdown")
            return True
        return False

    engine.interrupted = interrupted


#: how often the serving loop looks for delayed replies that fell due, wall s (at least)
RELEASE_S = 1e-3


def _releasing_delayed_replies(
    line: FaultyLine, host_port: list[PtyServer], time_s: Callable[[], float]
) -> Tick:
    """Real clock: replies a LINE:DEL fault holds leave from the serving loop's tick
    once they are due (with the virtual clock they leave with the next host bytes after
    time has passed).

    While a reply is held the loop sleeps until it is due by the simulated clock
    ``time_s`` (which follows the wall clock), not a period at a time: every wake-up
    takes the GIL from the engine thread."""

    def release() -> float:
        due = line.release()
        if due and host_port:
            host_port[0].send(due)
        next_s = line.next_release_s()
        return RELEASE_S if next_s is None else max(RELEASE_S, next_s - time_s())

    return release


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--clock",
        choices=[c.value for c in ClockKind],
        default="real",
        help="real: paced to the wall clock; virtual: advances on SYST:STEP",
    )
    parser.add_argument(
        "--fidelity",
        choices=[f.value for f in Fidelity],
        default="envelope",
        help="power-chain model",
    )
    parser.add_argument(
        "--link",
        metavar="PATH",
        default=None,
        help="also make a symlink PATH to the port (refused if PATH exists, unless it is "
        "a stale link of this user into /dev/pts that no live usmdrive serves)",
    )
    parser.add_argument(
        "--log",
        metavar="FILE",
        default=None,
        help="telemetry CSV, mode 0600: commands and measurements (must not "
        "exist; created once the port is up)",
    )
    parser.add_argument(
        "--baud-timing", action="store_true", help="pace bytes as a 115200 baud 8N1 line would"
    )
    parser.add_argument(
        "--scenario",
        metavar="FILE",
        default=None,
        help="TOML scenario: disturbance load and ambient profiles over "
        "simulated time, start conditions (see PROTOCOL.md)",
    )
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of the sensor noise (and of the line faults)"
    )
    parser.add_argument(
        "--can",
        metavar="SPEC",
        default=None,
        help="bench instruments on CAN: virtual:CHANNEL, slcan (an SLCAN "
        "adapter on a second pty, path on stdout's second line) or "
        "socketcan:IFACE (see docs/can.md)",
    )
    parser.add_argument(
        "--control",
        metavar="PATH",
        default=None,
        help="fault-injection control port: a second pty linked at PATH "
        "(refused if PATH exists, as for --link), never seen by the host; see PROTOCOL.md",
    )


def _check_log_path(path: str) -> None:
    """Refuse a ``--log`` path at once if it exists (it is created only once the port is
    up, so that a start that fails leaves nothing behind)."""
    if os.path.lexists(path):
        raise UsageError(f"--log {path}: file exists; not overwriting it")


def run(args: argparse.Namespace) -> int:
    diagnostics = Diagnostics()
    saved_stderr = sys.stderr
    # Every note of the session (and logging's and warnings' own) must not block.
    sys.stderr = DiagnosticStream(diagnostics)
    # Past the file size limit a write fails with EFBIG instead of killing the server.
    previous_xfsz = _ignore_file_size_signal()
    try:
        return _serve(args, diagnostics)
    finally:
        diagnostics.close()
        if previous_xfsz is not None:
            signal.signal(signal.SIGXFSZ, previous_xfsz)
        sys.stderr = saved_stderr


def _ignore_file_size_signal():
    """Ignore SIGXFSZ (main thread only); returns the previous handler, or None."""
    try:
        return signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    except ValueError:
        return None


def _serve(args: argparse.Namespace, diagnostics: Diagnostics) -> int:
    from usmdrive.transport import serve_pty
    from usmdrive.transport.signals import ignoring_stop_signals

    note = diagnostics.line
    for path in (args.link, args.control):  # before any pty of ours takes a number
        replaced = replace_stale_link(path)
        if replaced is not None:
            note(f"usmdrive: {replaced}")
    if args.log:
        _check_log_path(args.log)
    p = params.load(args.params)
    scenario = load_scenario(args.scenario) if args.scenario else None
    engine = Engine(
        p,
        ClockKind(args.clock),
        fidelity=Fidelity(args.fidelity),
        scenario=scenario,
        seed=args.seed,
    )
    jit.compile_kernels()  # before the port is announced: no first command waits on numba
    # --can: the bench as a CAN node; for slcan its adapter pty is served beside the port.
    can_bench, can_port = _attach_can(args.can, engine) if args.can else (None, None)
    log: list[TelemetryLog] = []  # created once the port is up
    # From here on the engine is touched only holding `shared` (docs/decisions.md).
    shared = SharedEngine(engine)
    interpreter = Interpreter(
        SnapshotInstrument(shared), on_frame=_frame_logger(log, engine) if args.log else None
    )

    def log_failed(message: str) -> None:
        note(f"usmdrive: {message}")
        shared.post_error(LOG_WRITE_FAILED, "Telemetry log write failed")

    def open_log() -> None:
        log.append(TelemetryLog(args.log, on_failure=log_failed))
        engine.observers.append(lambda e: log[0].sample(e.time_s, e.measurements()))

    engine_thread = None
    if engine.clock is not None:
        engine_tick = _guarded(lambda: _one_step(engine), shared.post_error, note)
        engine_thread = EngineThread(shared, engine_tick, on_failure=lambda _: _stop(host_port))
    tick: Tick | None = None
    host_port: list[PtyServer] = []
    companions = [(can_port, True)] if can_port is not None else []
    note(f"usmdrive: serving, clock {args.clock}, fidelity {args.fidelity}")
    control = None
    stats = None
    try:
        if args.control:  # the fault-injection port beside the host's; the host's line through it
            from usmdrive.faults.serve import ControlPort

            control = ControlPort(args.control, engine, interpreter, args.seed)
            # announced ports first: the CAN adapter's path stays on stdout's second line
            companions.append(control.companion)

        def on_server(server: PtyServer) -> None:
            _stop_steps_with(engine, server, interpreter)
            host_port.append(server)
            if args.log:
                open_log()
            if engine_thread is not None:
                engine_thread.start()

        if control is not None and engine_thread is not None:
            tick = _releasing_delayed_replies(control.handler, host_port, engine.time)
        if args.log:
            tick = _flushing(tick, log)
        stats = serve_pty(
            control.handler if control else interpreter,
            tick=tick,
            link=args.link,
            baud_timing=args.baud_timing,
            companions=companions,
            on_server=on_server,
            companion_hold=shared.holding,
        )
    finally:
        with ignoring_stop_signals():  # a second signal must not cut the cleanup short
            if engine_thread is not None:
                engine_thread.stop()  # before anything it ticks is closed
            if control is not None:
                control.close()
            if can_bench is not None:
                can_bench.close()
            if can_port is not None:
                can_port.close()
            # A start that failed before anything was recorded leaves no file behind.
            if log and (stats is not None or not log[0].discard_if_unused()):
                log[0].sample(engine.time_s, engine.measurements(), force=True)
                log[0].close()
    if engine_thread is not None and engine_thread.failure is not None:
        raise engine_thread.failure
    note(f"usmdrive: stopped ({stats})")
    if log:
        note(f"usmdrive: {log[0].summary()}")
    return 0
