"""A host fuzzing a live ``usmdrive serve --clock virtual`` through its pty.

A Hypothesis state machine sends valid and invalid commands (drawn from the command
table by :mod:`usmdrive.testing.strategies`), lines with bad bytes or over-long ones,
interrupted queries and error floods, steps simulated time and closes and reopens the
port, and checks every reply against :class:`~tests.fuzz.drive_model.DriveModel`:
settings read back as set (``FREQ?`` quantised to ``f_clk/N``), invalid input changes
nothing, the error queue holds exactly the expected standard codes in order, ``*RST``
restores the defaults, the output off means no drive voltage, and the speed stays
within the plant's no-load speed at the settings (never against the direction the
drive turns). One emulator process serves the whole module; each example starts with
``*RST`` and ``*CLS``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import strategies as st
from hypothesis.stateful import (
    RuleBasedStateMachine,
    invariant,
    precondition,
    rule,
    run_state_machine_as_test,
)

from tests.fuzz.bounds import NoLoadSpeeds
from tests.fuzz.drive_model import DriveModel, parse_errors
from tests.fuzz.live import LiveDrive
from tests.fuzz.profiles import budget
from usmdrive import params
from usmdrive.modes import Mode
from usmdrive.protocol import COMMAND_TABLE, Command, CommandId, ErrorCode, parse_line
from usmdrive.protocol.arguments import NumericParam
from usmdrive.protocol.commands import SPECS
from usmdrive.protocol.framer import MAX_LINE
from usmdrive.protocol.units import SECOND
from usmdrive.testing import strategies as usm

#: longest single SYST:STEP the machine sends, s (keeps an example to a second or so)
MAX_STEP_S = 0.5
#: the drain of the error queue is due when it holds this many entries ...
DRAIN_ENTRIES = 4
#: ... or this much simulated time has passed since the last (device errors arrive on
#: their own; draining often keeps them from overflowing the queue unseen), s
DRAIN_AFTER_S = 0.5
#: the code of a firmware failure the interpreter caught
FIRMWARE_ERROR = 100
#: warming above ambient after which the next example gets a fresh emulator, K
WARM_K = 3.0
#: DUAL and DIFF, and mode changes while the rotor turns, in the default run too (they
#: were left out while the engine blew up on them: tests/fuzz/test_regressions.py)
DUAL_MODES_BY_DEFAULT = True
#: the settings read back after every rule
READ_BACK = (
    "FREQ?",
    "PHAS?",
    "VOLT?",
    "MODE?",
    "DIR?",
    "OUTP?",
    "OUTP:RAMP?",
    "LOAD:TORQ?",
    "SYST:POW?",
    "SYST:TIME?",
    "MEAS:SPE?",
    "MEAS:VOLT?",
    "MEAS:VOLT? ROT",
    "MEAS:TEMP?",
)

# Numbers only: MAX would stand for the real command's 60 s.
_STEP_VALUES = usm.parameter_values(NumericParam(SECOND, 0.0, MAX_STEP_S, low_open=True)).filter(
    lambda tv: not tv[0][0].isalpha()
)
_UNITS = st.lists(
    st.one_of(usm.valid_commands(exclude=(CommandId.SYST_STEP,)), usm.invalid_commands()),
    min_size=1,
    max_size=6,
)
#: the settings that shape the drive, set before the motor is started
_DRIVE_SETUP = st.lists(
    usm.valid_commands(
        [
            SPECS[c]
            for c in (
                CommandId.PHAS,
                CommandId.VOLT,
                CommandId.MODE,
                CommandId.DIR,
                CommandId.OUTP_RAMP,
                CommandId.LOAD_TORQ,
            )
        ],
        query=False,
    ),
    max_size=4,
)
#: a frequency around the resonances (stator 47.5 kHz, rotor 48 kHz), Hz, or none
_NEAR_RESONANCE = st.none() | st.floats(46500.0, 49500.0).map(lambda f: round(f, 1))
_QUERY_HEADERS = st.sampled_from([s for s in COMMAND_TABLE if s.can_query]).flatmap(
    lambda spec: usm.header_spelling(spec.header, query=True)
)


def _parse(text: str) -> usm.ScpiText:
    (command,) = parse_line(text)
    assert isinstance(command, Command), text
    return usm.ScpiText(text, command=command)


_READ_BACK_UNITS = [_parse(text) for text in READ_BACK]


class Session:
    """What the module shares: the live drive and the plant's speed bounds."""

    def __init__(self, cwd: Path) -> None:
        p = params.load()
        self.cwd = cwd
        self.drive = LiveDrive(cwd)
        self.speeds = NoLoadSpeeds(p.plant)
        self.clock_hz = p.power.pwm.clock_hz
        self.period_s = p.firmware.control_period_s
        self.ambient_c = p.bench.ambient_temp_c
        #: examples run and emulator restarts (for the report)
        self.examples = 0
        self.restarts = 0

    def fresh_drive(self) -> LiveDrive:
        """The drive at ``*RST``, restarted if a run left it warm or broken.

        ``*RST`` does not cool the motor (PROTOCOL.md), so heat, or a plant that blew
        up, would carry into the next example: it would not replay the same, and the
        speed bounds hold at the reference temperature.
        """
        # What the last example left: a firmware failure (error 100) or heat.
        self.drive.resync()
        self.drive.send(b"SYST:ERR:ALL?;:MEAS:TEMP? STAT;:MEAS:TEMP? ROT\n")
        errors, stat, rot = self.drive.read_units(3)
        failed = any(code == FIRMWARE_ERROR for code, _ in parse_errors(errors))
        temps = (float(stat), float(rot))
        if failed or not all(math.isfinite(t) and t <= self.ambient_c + WARM_K for t in temps):
            self.drive.close()
            self.drive = LiveDrive(self.cwd)
            self.restarts += 1
        self.drive.send(b"*RST;*CLS;*ESE 0;*SRE 0\n")
        self.drive.sync()
        return self.drive


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Session]:
    s = Session(tmp_path_factory.mktemp("fuzz-serve"))
    yield s
    err = s.drive.close()
    assert "Traceback" not in err, err


def _reply_count(units: list[usm.ScpiText]) -> int:
    return sum(1 for u in units if u.valid and u.command.query)


class DriveMachine(RuleBasedStateMachine):
    """A host that knows the protocol, checking a live drive against the model."""

    session: Session
    dual_modes: bool

    def __init__(self) -> None:
        super().__init__()
        s = self.session
        s.examples += 1
        # From the defaults with empty queue and registers (masks too: *RST keeps them).
        self.live = s.fresh_drive()
        self.model = DriveModel(s.speeds, s.clock_hz, s.period_s)

    # ----------------------------------------------------------- helpers
    def _guarded(self, units: list[usm.ScpiText]) -> list[usm.ScpiText]:
        """The units, without the mode changes the engine is known to get wrong.

        Unless ``dual_modes`` is set: MODE DUAL|DIFF become STAT|ROT, and a change of
        mode while the rotor may still turn keeps the mode it has (the known engine
        bugs of tests/fuzz/test_regressions.py).
        """
        if self.dual_modes:
            return units
        mode = self.model.settings.mode
        turning = any(k is not None for k in self.model.relevant_keys())
        out = []
        for unit in units:
            c = unit.command
            if c is not None and not c.query:
                if c.id is CommandId.RST:
                    mode, turning = Mode.STAT, False
                elif c.id is CommandId.OUTP and c.args[0]:
                    turning = True
                elif c.id is CommandId.MODE:
                    wanted = {Mode.DUAL: Mode.STAT, Mode.DIFF: Mode.ROT}.get(c.args[0], c.args[0])
                    if turning:
                        wanted = mode
                    if wanted is not c.args[0]:
                        unit = usm.ScpiText(
                            f"MODE {wanted.value}",
                            command=Command(CommandId.MODE, False, (wanted,)),
                        )
                    mode = wanted
            out.append(unit)
        return out

    def _run(self, units: list[usm.ScpiText], *, terminator: bytes = b"\n") -> None:
        """Send units as one line and check every reply and error against the model."""
        units = self._guarded(units)
        line = usm.join_units([u.text for u in units]).encode("ascii")
        self.live.send(line + terminator)
        # One response message for the line, one unit per query (IEEE 488.2 8.4).
        replies = iter(self.live.read_units(_reply_count(units)))
        self._expect(units, replies)
        self.live.sync()

    def _expect(self, units: list[usm.ScpiText], replies: Iterator[str]) -> None:
        pending = False
        for unit in units:
            if not unit.valid:
                self.model.push(unit.error)  # type: ignore[arg-type]
                continue
            command: Command = unit.command  # type: ignore[assignment]
            if command.query:
                self.model.check_reply(command, next(replies), replies_pending=pending)
                pending = True
            else:
                self.model.apply(command)

    # ------------------------------------------------------------- rules
    @rule(units=_UNITS, terminator=st.sampled_from([b"\n", b"\r\n", b"\r"]))
    def send_commands(self, units: list[usm.ScpiText], terminator: bytes) -> None:
        self._run(units, terminator=terminator)

    @rule(value=_STEP_VALUES, header=st.sampled_from(["SYST:STEP", "system:step", ":SYST:STEP"]))
    def step_time(self, value: tuple[str, object], header: str) -> None:
        text, seconds = value
        self._run(
            [
                usm.ScpiText(
                    f"{header} {text}", command=Command(CommandId.SYST_STEP, False, (seconds,))
                )
            ]
        )

    @rule(
        garbage=usm.garbage_bytes(max_size=2 * MAX_LINE, allow_newline=False),
        bad=st.sampled_from([b"\x00", b"\x7f", b"\xff", b"\x1b"]),
        where=st.floats(0, 1),
    )
    def send_a_bad_line(self, garbage: bytes, bad: bytes, where: float) -> None:
        # A byte outside printable ASCII discards the whole line with one -101; an
        # over-long line gives one -363 whatever it holds.
        k = int(where * len(garbage))
        line = garbage[:k] + bad + garbage[k:] + b"X"
        self.live.send(line + b"\n")
        self.model.push(
            int(
                ErrorCode.INPUT_BUFFER_OVERRUN
                if len(line) > MAX_LINE
                else ErrorCode.INVALID_CHARACTER
            )
        )
        self.live.sync()

    @rule(first=_QUERY_HEADERS, then=usm.valid_commands(query=True, exclude=(CommandId.SYST_STEP,)))
    def interrupt_a_query(self, first: str, then: usm.ScpiText) -> None:
        # "FREQ?*IDN?": the first query is cut off (-410, no reply), the second runs.
        body = then.text.lstrip(" \t")
        if not body.startswith((":", "*")):
            body = ":" + body
        self.live.send(f"{first}{body}\n".encode("ascii"))
        self.model.push(int(ErrorCode.QUERY_INTERRUPTED))
        assert then.command is not None
        self.model.check_reply(then.command, self.live.read_replies(1)[0], replies_pending=False)
        self.live.sync()

    @rule(extra=st.integers(1, 8))
    def flood_the_queue(self, extra: int) -> None:
        # Drained in the same line, then filled past its 16 entries: the newest
        # becomes -350; read right away, before a device error can slip in.
        units = [usm.ScpiText("SYST:ERR:ALL?", command=Command(CommandId.SYST_ERR_ALL, True))]
        units += [usm.ScpiText("FOO", error=int(ErrorCode.UNDEFINED_HEADER))] * (16 + extra)
        self._run(units)
        expected = ",".join(['-113,"Undefined header"'] * 15 + ['-350,"Queue overflow"'])
        self.live.send(b"SYST:ERR:ALL?\n")
        assert self.live.read_replies(1) == [expected]
        self.model.queue.clear()
        self.live.sync()

    @rule(setup=_DRIVE_SETUP, frequency=_NEAR_RESONANCE)
    def start_the_motor(self, setup: list[usm.ScpiText], frequency: float | None) -> None:
        # Random commands rarely switch the output on; this runs the motor on purpose,
        # near the resonance where it turns fastest, at drawn settings.
        units = list(setup)
        if frequency is not None:
            units.append(
                usm.ScpiText(
                    f"FREQ {frequency!r}", command=Command(CommandId.FREQ, False, (frequency,))
                )
            )
        units.append(usm.ScpiText("OUTP ON", command=Command(CommandId.OUTP, False, (True,))))
        self._run(units)

    @rule()
    def reconnect(self) -> None:
        self.live.reconnect()
        self.live.sync()

    @rule()
    def reset(self) -> None:
        self._run([usm.ScpiText("*RST", command=Command(CommandId.RST, False))])

    # -------------------------------------------------------- invariants
    @invariant()
    def settings_and_physics_hold(self) -> None:
        self._run(_READ_BACK_UNITS)

    @precondition(
        lambda self: (
            len(self.model.queue) >= DRAIN_ENTRIES
            or self.model.time_s - self.model.last_drain_s >= DRAIN_AFTER_S
            or self.model.time_s < self.model.last_drain_s
        )
    )
    @invariant()
    def error_queue_is_as_expected(self) -> None:
        self._run([usm.ScpiText("SYST:ERR:ALL?", command=Command(CommandId.SYST_ERR_ALL, True))])


def _machine_for(session: Session, *, dual_modes: bool) -> type[DriveMachine]:
    return type("LiveDriveMachine", (DriveMachine,), {"session": session, "dual_modes": dual_modes})


def test_live_drive_against_the_model(session: Session) -> None:
    run_state_machine_as_test(
        _machine_for(session, dual_modes=DUAL_MODES_BY_DEFAULT),
        settings=budget(10, stateful_step_count=12),
    )
    assert session.drive.alive()


@pytest.mark.fuzz
def test_live_drive_against_the_model_deep(session: Session) -> None:
    run_state_machine_as_test(
        _machine_for(session, dual_modes=True),
        settings=budget(6, deep_run=True, stateful_step_count=40),
    )
    assert session.drive.alive()
