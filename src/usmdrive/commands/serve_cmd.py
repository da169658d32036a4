"""``usmdrive serve``: the drive controller on a virtual serial port."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

from usmdrive import params
from usmdrive.protocol import Interpreter
from usmdrive.protocol.framer import Frame, FrameKind
from usmdrive.sim import ClockKind, Engine, Fidelity
from usmdrive.sim.scenario import load_scenario
from usmdrive.telemetry import TelemetryLog

if TYPE_CHECKING:
    from usmdrive.bench.can import CanBench
    from usmdrive.faults.line import FaultyLine
    from usmdrive.transport import PtyServer

HELP = "serve the emulated drive controller on a pty (port path on stdout's first line)"


def _frame_logger(log: TelemetryLog, engine: Engine) -> Callable[[Frame], None]:
    """Record every line the host sends in the telemetry log, as the interpreter frames it."""

    def record(frame: Frame) -> None:
        text = frame.text if frame.kind is FrameKind.LINE else f"<{frame.kind.name}>"
        log.command(engine.time_s, text)

    return record


def _guarded(run_due, interpreter: Interpreter):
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
                sys.stderr.write(f"usmdrive: engine step failed: {kind}: {exc}\n")
                interpreter.push_device_error(100, "Internal firmware error")
            return 0.01

    return tick


def _attach_can(spec: str, engine: Engine) -> tuple[CanBench, PtyServer | None]:
    from usmdrive.bench.can import attach_can  # cantools only when --can is given

    return attach_can(spec, engine)


def _stop_steps_with(engine: Engine, server: PtyServer) -> None:
    """A SIGTERM or Ctrl-C during a long ``SYST:STEP`` ends the step, then the server."""
    engine.interrupted = lambda: server.stopping


def _releasing_delayed_replies(tick: Callable[[], float], line: FaultyLine,
                               host_port: list[PtyServer]) -> Callable[[], float]:
    """Real clock: replies a LINE:DEL fault holds leave from the tick once they are due
    (with the virtual clock they leave with the next host bytes after time has passed)."""

    def tick_and_release() -> float:
        delay = tick()
        due = line.release()
        if due and host_port:
            host_port[0].send(due)
        return min(delay, 1e-3) if line.held else delay

    return tick_and_release


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--clock", choices=[c.value for c in ClockKind], default="real",
                        help="real: paced to the wall clock; virtual: advances on SYST:STEP")
    parser.add_argument("--fidelity", choices=[f.value for f in Fidelity], default="envelope",
                        help="power-chain model")
    parser.add_argument("--link", metavar="PATH", default=None,
                        help="also make a symlink PATH to the port (refused if PATH exists)")
    parser.add_argument("--log", metavar="FILE", default=None,
                        help="telemetry CSV: commands and measurements (must not exist)")
    parser.add_argument("--baud-timing", action="store_true",
                        help="pace bytes as a 115200 baud 8N1 line would")
    parser.add_argument("--scenario", metavar="FILE", default=None,
                        help="TOML scenario: disturbance load and ambient profiles over "
                             "simulated time, start conditions (see PROTOCOL.md)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the sensor noise (and of the line faults)")
    parser.add_argument("--can", metavar="SPEC", default=None,
                        help="bench instruments on CAN: virtual:CHANNEL, slcan (an SLCAN "
                             "adapter on a second pty, path on stdout's second line) or "
                             "socketcan:IFACE (see docs/can.md)")
    parser.add_argument("--control", metavar="PATH", default=None,
                        help="fault-injection control port: a second pty linked at PATH "
                             "(refused if PATH exists), never seen by the host; see PROTOCOL.md")


def run(args: argparse.Namespace) -> int:
    from usmdrive.transport import serve_pty

    p = params.load(args.params)
    scenario = load_scenario(args.scenario) if args.scenario else None
    engine = Engine(p, ClockKind(args.clock), fidelity=Fidelity(args.fidelity),
                    scenario=scenario, seed=args.seed)
    # --can: the bench as a CAN node; for slcan its adapter pty is served beside the port.
    can_bench, can_port = _attach_can(args.can, engine) if args.can else (None, None)
    log = TelemetryLog(args.log) if args.log else None
    interpreter = Interpreter(engine.firmware,
                              on_frame=_frame_logger(log, engine) if log is not None else None)
    if log is not None:
        engine.observers.append(lambda e: log.sample(e.time_s, e.measurements()))
    tick = _guarded(engine.run_due, interpreter) if engine.clock is not None else None
    companions = [(can_port, True)] if can_port is not None else []
    sys.stderr.write(f"usmdrive: serving, clock {args.clock}, fidelity {args.fidelity}\n")
    control = None
    try:
        if args.control:  # the fault-injection port beside the host's; the host's line through it
            from usmdrive.faults.serve import ControlPort

            control = ControlPort(args.control, engine, interpreter, args.seed)
            # announced ports first: the CAN adapter's path stays on stdout's second line
            companions.append(control.companion)
        host_port: list[PtyServer] = []

        def on_server(server: PtyServer) -> None:
            _stop_steps_with(engine, server)
            host_port.append(server)

        if control is not None and tick is not None:
            tick = _releasing_delayed_replies(tick, control.handler, host_port)
        stats = serve_pty(control.handler if control else interpreter, tick=tick, link=args.link,
                          baud_timing=args.baud_timing, companions=companions,
                          on_server=on_server)
    finally:
        if control is not None:
            control.close()
        if can_bench is not None:
            can_bench.close()
        if can_port is not None:
            can_port.close()
        if log is not None:
            log.sample(engine.time_s, engine.measurements(), force=True)
            log.close()
    sys.stderr.write(f"usmdrive: stopped ({stats})\n")
    return 0
