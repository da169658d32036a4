"""The hardware models' own fault states: SDA held low, a frozen INA226, the fault types."""

from __future__ import annotations

import numpy as np
import pytest

from usmdrive import params
from usmdrive.faults import (
    BridgeShort,
    FaultKind,
    FaultRangeError,
    Group,
    LineDelay,
    LineDrop,
    ResonanceJump,
    SupplySag,
)
from usmdrive.faults.injector import shoot_through_a
from usmdrive.firmware_model.watches import Debounced
from usmdrive.power.i2c import I2cBus, read_register, write_register
from usmdrive.power.ina226 import CURRENT, CVRF, MASK, SHUNT, Ina226
from usmdrive.protocol import Vibrator

P = params.load()


def _sensor() -> Ina226:
    return Ina226(0x40, 0.01, np.random.default_rng(0), 5e-6, 1e-3)


def test_sda_held_low_stops_every_transfer_and_recovery_cannot_release_it() -> None:
    bus = I2cBus()
    sensor = _sensor()
    bus.attach(sensor)
    assert write_register(bus, 0x40, 0x05, 0x1000)
    assert read_register(bus, 0x40, 0x05) == 0x1000
    bus.sda_stuck_low = True
    assert not bus.sda_high()
    assert read_register(bus, 0x40, 0x05) is None
    assert not write_register(bus, 0x40, 0x05, 0x2000)
    assert not bus.recover()
    bus.sda_stuck_low = False
    assert bus.recover()
    assert read_register(bus, 0x40, 0x05) == 0x1000  # the write never reached the part


def test_frozen_ina226_keeps_its_results_and_stops_flagging_conversions() -> None:
    sensor = _sensor()
    sensor.write_register(0x05, 2048)
    sensor.feed(0.01, 1.0, 12.0)
    before = dict(sensor.registers)
    assert sensor.read_register(MASK) & CVRF
    sensor.frozen = True
    sensor.feed(0.05, 3.0, 12.0)
    assert sensor.registers[SHUNT] == before[SHUNT]
    assert sensor.registers[CURRENT] == before[CURRENT]
    assert not sensor.read_register(MASK) & CVRF
    sensor.frozen = False
    sensor.feed(0.01, 3.0, 12.0)
    assert sensor.registers[SHUNT] > before[SHUNT] * 2.5  # 3 A now, was 1 A


def test_shoot_through_current_is_half_the_bus_over_r_on() -> None:
    assert shoot_through_a(12.0, 0.02) == pytest.approx(300.0)
    assert shoot_through_a(12.0, 0.02) > 10 * P.firmware.trip_current_a


@pytest.mark.parametrize("make", [
    lambda: SupplySag(-0.1), lambda: SupplySag(float("nan")), lambda: LineDrop(1.01),
    lambda: LineDelay(0.0), lambda: LineDelay(11.0), lambda: ResonanceJump(1e5),
])
def test_fault_arguments_are_checked(make) -> None:
    with pytest.raises(FaultRangeError):
        make()


def test_fault_identity_and_description() -> None:
    assert BridgeShort(Group.AP).key == (FaultKind.BRIDGE_SHORT, Group.AP)
    assert SupplySag(9.0).key == (FaultKind.SUPPLY_SAG, None)
    assert ResonanceJump(-50.0, Vibrator.ROT).describe() == "RES:JUMP,-50.0,ROT"
    assert ResonanceJump(-50.0).describe() == "RES:JUMP,-50.0"
    assert Group.AP.index == 2 and Group.BP.label == "B'"


def test_debounce_counts_time_between_observations_only() -> None:
    watch = Debounced(0.005)
    assert not watch.update(0.1, True)  # first sighting: the long tick before does not count
    assert watch.pending
    assert not watch.update(0.004, True)
    assert watch.update(0.001, True)  # 5 ms between first and latest sighting
    assert not watch.update(0.001, True)  # once per outage
    assert not watch.update(0.001, False)
    assert not watch.pending and not watch.reported
