"""TI INA226 current/power monitor on the I2C bus (register-level model).

Register map (datasheet SBOS547): 0x00 configuration (AVG bits 11-9, VBUSCT 8-6,
VSHCT 5-3, MODE 2-0, RST bit 15; reset value 0x4127), 0x01 shunt voltage (signed,
2.5 uV/LSB), 0x02 bus voltage (1.25 mV/LSB), 0x03 power (25 x current LSB), 0x04 current
(``shunt * CAL / 2048``), 0x05 calibration (``CAL = 0.00512 / (current_LSB R_shunt)``),
0x06 mask/enable, 0x07 alert limit, 0xFE manufacturer ID 0x5449, 0xFF die ID 0x2260.

The ADC integrates over each conversion time; with averaging the result registers update
once per ``AVG x (t_shunt + t_bus)`` in continuous shunt-and-bus mode, and only then. The
model keeps the charge and volt-seconds it was fed during the running conversion, adds
seeded Gaussian noise per conversion and quantises to the LSBs.

``frozen`` models a part whose result registers stop updating (a latched-up ADC): it
still answers on the bus, but shunt, bus, current and power keep their last values and
the conversion-ready flag is no longer set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usmdrive.errors import UsageError
from usmdrive.params.power import SensorParams

CONFIG, SHUNT, BUS, POWER, CURRENT, CALIBRATION, MASK, ALERT = range(8)
MANUFACTURER_ID, DIE_ID = 0xFE, 0xFF
MANUFACTURER_VALUE, DIE_VALUE = 0x5449, 0x2260
CONFIG_RESET = 0x4127
SHUNT_LSB_V = 2.5e-6
BUS_LSB_V = 1.25e-3
AVERAGES = (1, 4, 16, 64, 128, 256, 512, 1024)
CONVERSION_S = (140e-6, 204e-6, 332e-6, 588e-6, 1.1e-3, 2.116e-3, 4.156e-3, 8.244e-3)
#: mask/enable bits
CVRF = 1 << 3  #: conversion ready flag (cleared by reading mask/enable)
AFF = 1 << 4  #: alert function flag
SOL, SUL, BOL, BUL, POL = (1 << 15), (1 << 14), (1 << 13), (1 << 12), (1 << 11)
ALERT_BITS = SOL | SUL | BOL | BUL | POL
WRITABLE = {CONFIG, CALIBRATION, MASK, ALERT}


def current_lsb_for(max_expected_current_a: float) -> float:
    """Datasheet current LSB ``max_expected_current / 2^15``, A."""
    return max_expected_current_a / 2**15


def calibration_for(current_lsb_a: float, shunt_ohm: float) -> int:
    """Datasheet calibration value ``0.00512 / (current_LSB R_shunt)`` (15 bits)."""
    return min(0x7FFF, int(0.00512 / (current_lsb_a * shunt_ohm)))


def _clamp(value: int, low: int, high: int) -> int:
    """``value`` limited to ``low..high`` (the register's signed or unsigned range)."""
    return low if value < low else high if value > high else int(value)


def _s16(value: int) -> int:
    return value - 0x10000 if value & 0x8000 else value


@dataclass
class Ina226:
    """One INA226 on a shunt in a 12 V feed.

    Parameters
    ----------
    address : int
        7-bit I2C address.
    shunt_ohm : float
        Shunt resistance, ohm.
    rng : numpy.random.Generator
        Noise source.
    noise_shunt_v, noise_bus_v : float
        RMS noise of one conversion, V.
    """

    address: int
    shunt_ohm: float
    rng: np.random.Generator
    noise_shunt_v: float = 0.0
    noise_bus_v: float = 0.0
    #: skip whole cycles of a long constant feed (same results, same random stream)
    fast_forward: bool = True
    responsive: bool = True
    #: result registers no longer update (the part still answers on the bus)
    frozen: bool = False
    time_s: float = 0.0
    registers: dict[int, int] = field(default_factory=dict)
    _pointer: int = 0
    _byte_index: int = 0
    _read_phase: int = 0
    _cycle_start: float = 0.0
    _charge: float = 0.0
    _volt_seconds: float = 0.0
    _cycle_running: bool = True
    _pending: int = 0
    _latched: int = 0
    #: (config, mode, averages, cycle) of the configuration last asked (the feed and
    #: every conversion ask them; the register changes rarely)
    _timing: tuple[int, int, int, float] = (-1, 0, 1, 0.0)

    def __post_init__(self) -> None:
        self.reset()

    @classmethod
    def from_params(cls, sensor: SensorParams, address: int,
                    rng: np.random.Generator) -> Ina226:
        """A sensor from the parameter set's shunt and noise values."""
        return cls(address, sensor.shunt_resistance_ohm, rng, sensor.noise_shunt_v,
                   sensor.noise_bus_v)

    # ----------------------------------------------------------------- registers
    def reset(self) -> None:
        """Power-on reset: every register to its datasheet default."""
        self.registers = {CONFIG: CONFIG_RESET, SHUNT: 0, BUS: 0, POWER: 0, CURRENT: 0,
                          CALIBRATION: 0, MASK: 0, ALERT: 0}
        self._restart_cycle()

    @property
    def averages(self) -> int:
        """Samples averaged per result (AVG field)."""
        return AVERAGES[(self.registers[CONFIG] >> 9) & 7]

    @property
    def bus_conversion_s(self) -> float:
        """Bus-voltage conversion time (VBUSCT), s."""
        return CONVERSION_S[(self.registers[CONFIG] >> 6) & 7]

    @property
    def shunt_conversion_s(self) -> float:
        """Shunt-voltage conversion time (VSHCT), s."""
        return CONVERSION_S[(self.registers[CONFIG] >> 3) & 7]

    @property
    def mode(self) -> int:
        """Operating mode field (0..7)."""
        return self.registers[CONFIG] & 7

    @property
    def cycle_s(self) -> float:
        """Time from one result update to the next in the current mode, s (inf if idle)."""
        return self._config_timing()[3]

    def _config_timing(self) -> tuple[int, int, int, float]:
        """(config, mode, averages, cycle_s) of the configuration register now."""
        config = self.registers[CONFIG]
        timing = self._timing
        if timing[0] != config:
            mode = config & 7
            averages = AVERAGES[(config >> 9) & 7]
            if mode & 3 == 0:
                cycle = float("inf")
            else:
                t = (CONVERSION_S[(config >> 3) & 7] if mode & 1 else 0.0) + \
                    (CONVERSION_S[(config >> 6) & 7] if mode & 2 else 0.0)
                cycle = averages * t
            timing = self._timing = (config, mode, averages, cycle)
        return timing

    def _restart_cycle(self) -> None:
        self._cycle_start = self.time_s
        self._charge = 0.0
        self._volt_seconds = 0.0
        self._cycle_running = (self.mode & 3) != 0

    def write_register(self, register: int, value: int) -> None:
        """Register write as the part handles it (read-only registers ignore writes)."""
        value &= 0xFFFF
        if register == CONFIG:
            if value & 0x8000:
                self.reset()
                return
            self.registers[CONFIG] = value
            self._restart_cycle()
        elif register == CALIBRATION:
            self.registers[CALIBRATION] = value & 0x7FFF
            self._derive()
        elif register == MASK:
            self.registers[MASK] = (self.registers[MASK] & 0x001F) | (value & 0xFC03)
        elif register == ALERT:
            self.registers[ALERT] = value

    def read_register(self, register: int) -> int:
        """Register read as the part answers it (reading mask/enable clears CVRF)."""
        if register == MANUFACTURER_ID:
            return MANUFACTURER_VALUE
        if register == DIE_ID:
            return DIE_VALUE
        value = self.registers.get(register, 0)
        if register == MASK:
            self.registers[MASK] = value & ~(CVRF | AFF)
        return value

    # ----------------------------------------------------------------- conversions
    def feed(self, duration_s: float, current_a: float, bus_voltage_v: float) -> None:
        """Advance simulated time with the true current and bus voltage held constant.

        Parameters
        ----------
        duration_s : float
            Time to advance, s.
        current_a : float
            True current through the shunt, A.
        bus_voltage_v : float
            True bus voltage at the IN- pin, V.
        """
        if duration_s < 0:
            raise UsageError("cannot feed the sensor a negative duration")
        end = self.time_s + duration_s
        _, mode, _, cycle = self._config_timing()  # the configuration cannot change here
        first = True
        while self._cycle_running:
            cycle_end = self._cycle_start + cycle
            if cycle_end > end:
                break
            if (not first and self.fast_forward and not self.frozen
                    and not self.registers[MASK] & ALERT_BITS):
                # Whole cycles under constant input give identical results but for their
                # noise, and only the last one stays in the registers: draw the skipped
                # cycles' noise (so the random stream is the same) and move on.
                skip = int((end - self._cycle_start) / cycle) - 1
                if skip > 0:
                    draws = skip * ((mode & 1) + ((mode >> 1) & 1))
                    self.rng.standard_normal(draws)
                    self.registers[MASK] |= CVRF
                    self._cycle_start += skip * cycle
                    self.time_s = self._cycle_start
                    continue
            first = False
            dt = cycle_end - self.time_s
            self._charge += current_a * dt
            self._volt_seconds += bus_voltage_v * dt
            self.time_s = cycle_end
            self._complete()
        if self._cycle_running:
            dt = end - self.time_s
            self._charge += current_a * dt
            self._volt_seconds += bus_voltage_v * dt
        self.time_s = end

    def _complete(self) -> None:
        if self.frozen:
            # The conversion ends but nothing reaches the result registers.
            self._cycle_start = self.time_s
            self._charge = 0.0
            self._volt_seconds = 0.0
            return
        _, full_mode, n, cycle = self._config_timing()
        mode = full_mode & 3
        registers = self.registers
        if mode & 1:
            shunt_v = self._charge / cycle * self.shunt_ohm
            shunt_v += self.rng.normal(0.0, self.noise_shunt_v / math.sqrt(n))
            code = _clamp(round(shunt_v / SHUNT_LSB_V), -32768, 32767)
            registers[SHUNT] = code & 0xFFFF
        if mode & 2:
            bus_v = self._volt_seconds / cycle
            bus_v += self.rng.normal(0.0, self.noise_bus_v / math.sqrt(n))
            registers[BUS] = _clamp(round(bus_v / BUS_LSB_V), 0, 0x7FFF)
        self._derive()
        registers[MASK] |= CVRF
        self._check_alert()
        triggered = full_mode < 4
        self._cycle_start = self.time_s
        self._charge = 0.0
        self._volt_seconds = 0.0
        self._cycle_running = not triggered

    def _derive(self) -> None:
        registers = self.registers
        current = int(_s16(registers[SHUNT]) * registers[CALIBRATION] / 2048)
        current = _clamp(current, -32768, 32767)
        registers[CURRENT] = current & 0xFFFF
        registers[POWER] = min(abs(current) * registers[BUS] // 20000, 0xFFFF)

    def _check_alert(self) -> None:
        mask = self.registers[MASK]
        if not mask & ALERT_BITS:
            return  # no limit enabled (the usual case): nothing can trip
        limit = self.registers[ALERT]
        shunt = _s16(self.registers[SHUNT])
        tripped = ((mask & SOL and shunt > _s16(limit)) or (mask & SUL and shunt < _s16(limit))
                   or (mask & BOL and self.registers[BUS] > limit)
                   or (mask & BUL and self.registers[BUS] < limit)
                   or (mask & POL and self.registers[POWER] > limit))
        if tripped:
            self.registers[MASK] |= AFF

    # ----------------------------------------------------------------- I2C slave
    def i2c_start(self, read: bool) -> bool:
        """Addressed: ACK unless made unresponsive."""
        if not self.responsive:
            return False
        self._byte_index = 0
        self._read_phase = 0
        return True

    def i2c_write(self, byte: int) -> bool:
        """First byte is the register pointer, then MSB and LSB of a register write."""
        if not self.responsive:
            return False
        if self._byte_index == 0:
            self._pointer = byte
            self._pending = 0
        elif self._byte_index == 1:
            self._pending = byte << 8
        elif self._byte_index == 2:
            if self._pointer in WRITABLE:
                self.write_register(self._pointer, self._pending | byte)
        else:
            return False  # more than a register's worth: NACK
        self._byte_index += 1
        return True

    def i2c_read(self) -> int:
        """MSB then LSB of the register at the pointer (the pointer stays)."""
        if not self.responsive:
            return 0xFF
        if self._read_phase % 2 == 0:
            self._latched = self.read_register(self._pointer)
            out = self._latched >> 8
        else:
            out = self._latched & 0xFF
        self._read_phase += 1
        return out

    def i2c_stop(self) -> None:
        """Stop: nothing to do (the pointer is kept)."""
        self._byte_index = 0


def vibrator_sensors(sensor: SensorParams, rng: np.random.Generator) -> tuple[Ina226, Ina226]:
    """The stator's and the rotor's sensor (addresses from the parameters), uncalibrated.

    The firmware writes :func:`calibration_for` into register 0x05 at start-up, as on the
    bench; until then the current and power registers read 0.
    """
    return (Ina226.from_params(sensor, sensor.stator_address, rng),
            Ina226.from_params(sensor, sensor.rotor_address, rng))


def sensor_calibration(sensor: SensorParams) -> tuple[float, int]:
    """(current LSB in A, calibration register value) for the parameter set."""
    lsb = current_lsb_for(sensor.max_expected_current_a)
    return lsb, calibration_for(lsb, sensor.shunt_resistance_ohm)
