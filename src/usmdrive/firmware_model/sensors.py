"""The firmware's I2C master: configures and polls the two INA226 current sensors.

Besides reading the current register it does what the bench firmware does about a
misbehaving bus: before a poll it checks that SDA is free and, if it is held low, runs
the bus-recovery sequence a few times; and it watches each sensor's readings for a
value that no longer moves (a frozen sensor), which the sensor's own noise makes
improbable while the sensor is alive.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from usmdrive.power.i2c import I2cBus, read_register, write_register

REG_CONFIG = 0x00
REG_CURRENT = 0x04
REG_CALIBRATION = 0x05
#: repeats of a reading after which the firmware stops skipping control periods
SUSPECT_REPEATS = 3


def _signed(value: int) -> int:
    return value - 0x10000 if value & 0x8000 else value


@dataclass(frozen=True)
class PollEvents:
    """What one control period's polling found.

    Attributes
    ----------
    lost : tuple of int
        Sensors (0 stator, 1 rotor) that stopped answering.
    frozen : tuple of int
        Sensors whose reading was just judged frozen.
    """

    lost: tuple[int, ...] = ()
    frozen: tuple[int, ...] = ()


@dataclass
class SensorPoller:
    """Reads each vibrator's supply current over I2C every ``period_s`` seconds.

    Attributes
    ----------
    bus : I2cBus
        The bus the sensors hang on.
    addresses : tuple of int
        7-bit addresses of the stator's and the rotor's sensor.
    current_lsb_a : float
        Current register LSB, A.
    calibration : int
        Value written to the calibration register.
    config : int
        Value written to the configuration register.
    period_s : float
        Polling period, s.
    frozen_polls : int
        Identical readings in a row (while watched) that mean a frozen sensor; 0: never.
    recovery_attempts : int
        Bus-recovery sequences per poll when SDA is held low.
    currents : list of float
        Last good reading per sensor, A.
    answering : list of bool
        Whether each sensor answered its last poll.
    frozen : list of bool
        Whether each sensor's reading is judged frozen now.
    recoveries : int
        Bus-recovery sequences run so far.
    """

    bus: I2cBus
    addresses: tuple[int, int]
    current_lsb_a: float
    calibration: int
    config: int
    period_s: float
    frozen_polls: int = 0
    recovery_attempts: int = 3
    currents: list[float] = field(default_factory=lambda: [0.0, 0.0])
    answering: list[bool] = field(default_factory=lambda: [True, True])
    frozen: list[bool] = field(default_factory=lambda: [False, False])
    recoveries: int = 0
    _configured: list[bool] = field(default_factory=lambda: [False, False])
    _last_raw: list[int | None] = field(default_factory=lambda: [None, None])
    _repeats: list[int] = field(default_factory=lambda: [0, 0])
    _since: float = 0.0

    def tick(self, dt: float, *, watch_frozen: bool = False) -> PollEvents:
        """Advance ``dt`` seconds; poll when due.

        Parameters
        ----------
        dt : float
            Time since the last call, s.
        watch_frozen : bool
            Count identical readings toward a frozen sensor (the firmware arms it
            while the output runs).
        """
        self._since += dt
        if self._since < self.period_s:
            return PollEvents()
        self._since = 0.0
        if not self._bus_free():
            lost = tuple(i for i, ok in enumerate(self.answering) if ok)
            self.answering = [False, False]
            self._configured = [False, False]
            return PollEvents(lost=lost)
        lost, frozen = [], []
        for i, address in enumerate(self.addresses):
            raw = self._poll(i, address)
            if raw is None and self.answering[i]:
                lost.append(i)
            self.answering[i] = raw is not None
            if raw is not None and self._judge_frozen(i, raw, watch_frozen):
                frozen.append(i)
        return PollEvents(tuple(lost), tuple(frozen))

    def probe(self) -> tuple[bool, bool]:
        """Whether each sensor acknowledges a read of its configuration register now.

        The self-test's presence check (``*TST?``): it reads, never writes, and does not
        touch the polling state. A bus with SDA held low answers for neither.
        """
        if not self.bus.sda_high():
            return (False, False)
        stator, rotor = (read_register(self.bus, a, REG_CONFIG) is not None
                         for a in self.addresses)
        return (stator, rotor)

    @property
    def faulty(self) -> bool:
        """A sensor does not answer, or its reading is judged frozen."""
        return not all(self.answering) or any(self.frozen)

    @property
    def suspect(self) -> bool:
        """A sensor has repeated its reading and may be on its way to being judged frozen."""
        return any(r >= SUSPECT_REPEATS and not f
                   for r, f in zip(self._repeats, self.frozen, strict=True))

    def _bus_free(self) -> bool:
        """SDA is high, at once or after bus recovery."""
        if self.bus.sda_high():
            return True
        for _ in range(self.recovery_attempts):
            self.recoveries += 1
            if self.bus.recover():
                return True
        return False

    def _judge_frozen(self, i: int, raw: int, watched: bool) -> bool:
        """Track repeats of sensor ``i``'s raw reading; True when it is newly judged frozen."""
        same = raw == self._last_raw[i]
        self._last_raw[i] = raw
        if not same:
            self._repeats[i] = 0
            self.frozen[i] = False  # it moves again: re-armed
            return False
        if not watched or self.frozen_polls <= 0:
            self._repeats[i] = 0
            return False
        self._repeats[i] += 1
        if self._repeats[i] + 1 >= self.frozen_polls and not self.frozen[i]:
            self.frozen[i] = True
            return True
        return False

    def _poll(self, i: int, address: int) -> int | None:
        """One sensor's raw current register, configuring it first if needed; None on NACK."""
        if not self._configured[i]:
            if not (write_register(self.bus, address, REG_CONFIG, self.config)
                    and write_register(self.bus, address, REG_CALIBRATION, self.calibration)):
                return None
            self._configured[i] = True
        raw = read_register(self.bus, address, REG_CURRENT)
        if raw is None:
            self._configured[i] = False  # a sensor that comes back needs configuring again
            return None
        self.currents[i] = _signed(raw) * self.current_lsb_a
        return raw
