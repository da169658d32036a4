"""Byte-level I2C bus: start, address + R/W, ACK/NACK per byte, repeated start, stop.

A device that is absent or does not answer leaves SDA high: its address byte is NACKed
and a byte read from it reads 0xFF. Nothing raises for a silent device; the master sees
the NACK, as the FPGA's I2C master does.

SDA held low (a shorted line, or a slave latched mid-byte) stops every transfer: the
master loses arbitration on the first 1 bit it sends (every address byte has one), so
no byte is acknowledged and a read clocks in 0x00. :meth:`I2cBus.recover` is the bus
clear of the I2C specification (UM10204 3.1.16): nine SCL clocks and a STOP, after
which SDA is high again unless something still holds it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from usmdrive.errors import UsageError

IDLE_BYTE = 0xFF  #: what a read returns with nobody driving SDA


class I2cDevice(Protocol):
    """What a slave on the bus implements."""

    address: int

    def i2c_start(self, read: bool) -> bool:
        """Addressed after a (repeated) start; return True to ACK."""

    def i2c_write(self, byte: int) -> bool:
        """A byte written by the master; return True to ACK."""

    def i2c_read(self) -> int:
        """Next byte the slave sends."""

    def i2c_stop(self) -> None:
        """Stop condition seen."""


@dataclass
class I2cBus:
    """The bus with its slaves; the master drives it byte by byte.

    Attributes
    ----------
    devices : dict
        7-bit address -> device.
    """

    devices: dict[int, I2cDevice] = field(default_factory=dict)
    #: SDA held low by a fault that bus recovery cannot release (a short to ground)
    sda_stuck_low: bool = False
    _active: I2cDevice | None = field(default=None, init=False)
    _in_transfer: bool = field(default=False, init=False)
    _expect_address: bool = field(default=False, init=False)
    _reading: bool = field(default=False, init=False)

    def attach(self, device: I2cDevice) -> None:
        """Connect a device at its address."""
        if not 0x08 <= device.address <= 0x77:
            raise UsageError(f"I2C address 0x{device.address:02X} outside 0x08..0x77")
        if device.address in self.devices:
            raise UsageError(f"I2C address 0x{device.address:02X} already taken")
        self.devices[device.address] = device

    def detach(self, address: int) -> None:
        """Remove the device at ``address`` (it is then absent: NACK)."""
        self.devices.pop(address, None)

    def sda_high(self) -> bool:
        """Whether SDA is released (high) while the bus is idle: a START is possible."""
        return not self.sda_stuck_low

    def recover(self) -> bool:
        """Bus clear: nine SCL clocks then a STOP; returns whether SDA is high afterwards.

        The clocks let a slave that holds SDA in the middle of a byte finish it; our
        slaves never do, so only a stuck line keeps SDA low.
        """
        self.stop()
        return self.sda_high()

    def start(self) -> None:
        """START, or a repeated START inside a transfer; the next byte is an address."""
        self._in_transfer = True
        self._expect_address = True
        self._active = None

    def stop(self) -> None:
        """STOP: ends the transfer."""
        if self._active is not None:
            self._active.i2c_stop()
        for device in self.devices.values():
            if device is not self._active:
                device.i2c_stop()
        self._active = None
        self._in_transfer = False
        self._expect_address = False

    def write_byte(self, byte: int) -> bool:
        """Master sends one byte; returns the ACK (True) or NACK (False) it got."""
        if not 0 <= byte <= 0xFF:
            raise UsageError(f"not a byte: {byte}")
        if not self._in_transfer:
            raise UsageError("I2C byte sent outside a START ... STOP transfer")
        if self.sda_stuck_low:
            return False  # arbitration lost on the first 1 bit: nobody hears the byte
        if self._expect_address:
            self._expect_address = False
            address, read = byte >> 1, bool(byte & 1)
            device = self.devices.get(address)
            if device is None or not device.i2c_start(read):
                self._active = None
                return False
            self._active, self._reading = device, read
            return True
        if self._active is None or self._reading:
            return False
        return self._active.i2c_write(byte)

    def read_byte(self, ack: bool) -> int:
        """Master clocks in one byte and answers ACK (more wanted) or NACK (last byte)."""
        if not self._in_transfer or self._expect_address:
            raise UsageError("I2C read outside an addressed transfer")
        if self.sda_stuck_low:
            return 0x00
        if self._active is None or not self._reading:
            return IDLE_BYTE
        return self._active.i2c_read() & 0xFF


def write_register(bus: I2cBus, address: int, register: int, value: int) -> bool:
    """Write a 16-bit register big-endian (pointer, MSB, LSB); False on any NACK."""
    bus.start()
    try:
        if not bus.write_byte(address << 1):
            return False
        return all(bus.write_byte(b) for b in (register, (value >> 8) & 0xFF, value & 0xFF))
    finally:
        bus.stop()


def read_register(bus: I2cBus, address: int, register: int) -> int | None:
    """Set the pointer, repeated START, read 16 bits big-endian; None on a NACK."""
    bus.start()
    try:
        if not bus.write_byte(address << 1) or not bus.write_byte(register):
            return None
        bus.start()  # repeated start
        if not bus.write_byte((address << 1) | 1):
            return None
        msb = bus.read_byte(ack=True)
        lsb = bus.read_byte(ack=False)
        return (msb << 8) | lsb
    finally:
        bus.stop()
