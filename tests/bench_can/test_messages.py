"""The shipped DBC: messages, units, cycle times, encode/decode round trips."""

from __future__ import annotations

import can
import cantools
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from usmdrive.bench.can import (
    BRAKE_CMD,
    BROADCAST,
    SPEED,
    STATUS,
    TEMPS,
    TORQUE,
    CanFrameError,
    brake_range_nm,
    cycle_times_s,
    dbc_path,
    decode,
    encode,
)

EXPECTED = {
    BRAKE_CMD: (0x100, 2, {"BrakeSetpoint": "N*m"}),
    SPEED: (0x200, 2, {"Speed": "rpm"}),
    TORQUE: (0x210, 6, {"Torque": "N*m", "Brake": "N*m", "Power": "W"}),
    TEMPS: (0x220, 6, {"StatorTemp": "degC", "RotorTemp": "degC", "AmbientTemp": "degC"}),
    STATUS: (0x230, 8, {"AliveCounter": None, "BrakeAccepted": None, "BrakeRejected": None,
                        "FramesMalformed": None, "OutputOn": None, "SupplyOn": None,
                        "Tripped": None, "LastBrakeRejected": None}),
}


def test_the_dbc_file_ships_with_the_package_and_other_tools_read_it(database) -> None:
    path = dbc_path()
    assert path.is_file()
    from_file = cantools.database.load_file(str(path))
    assert sorted(m.name for m in from_file.messages) == sorted(EXPECTED)
    assert sorted(m.name for m in database.messages) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_message_has_its_identifier_length_and_units(database, name: str) -> None:
    frame_id, length, units = EXPECTED[name]
    message = database.get_message_by_name(name)
    assert message.frame_id == frame_id
    assert not message.is_extended_frame
    assert message.length == length
    assert {s.name: s.unit for s in message.signals} == units
    assert message.senders == (["HOST"] if name == BRAKE_CMD else ["BENCH"])


def test_cycle_times_come_from_the_dbc_in_seconds(database) -> None:
    assert cycle_times_s(database) == {SPEED: 0.01, TORQUE: 0.01, TEMPS: 0.1, STATUS: 0.1}
    assert tuple(cycle_times_s(database)) == BROADCAST
    assert database.get_message_by_name(BRAKE_CMD).cycle_time is None  # event, not cyclic


def test_brake_signal_range_is_the_protocols_load_torque_range(database) -> None:
    signal = database.get_message_by_name(BRAKE_CMD).get_signal_by_name("BrakeSetpoint")
    assert (signal.minimum, signal.maximum) == brake_range_nm() == (0.0, 2.0)


def test_speed_round_trip_by_hand(database) -> None:
    frame = encode(database, SPEED, {"Speed": -26.61}, timestamp=1.25)
    assert frame.arbitration_id == 0x200 and not frame.is_extended_id
    # -2661 as little-endian int16
    assert bytes(frame.data) == (-2661).to_bytes(2, "little", signed=True)
    assert frame.timestamp == 1.25
    assert decode(database, frame) == (SPEED, {"Speed": pytest.approx(-26.61, abs=1e-9)})


@pytest.mark.parametrize("name, scales", [
    (SPEED, [0.01]), (TORQUE, [1e-4, 1e-4, 1e-3]), (TEMPS, [0.01] * 3), (BRAKE_CMD, [1e-3]),
])
def test_resolution_of_each_physical_signal(database, name: str, scales: list[float]) -> None:
    assert [s.scale for s in database.get_message_by_name(name).signals] == scales


@pytest.mark.parametrize("name", [SPEED, TORQUE, TEMPS, BRAKE_CMD])
@settings(max_examples=40, deadline=None)
@given(fraction=st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3))
def test_round_trip_is_exact_to_half_a_step_over_the_whole_range(database, name: str,
                                                                  fraction) -> None:
    message = database.get_message_by_name(name)
    values = {s.name: s.minimum + f * (s.maximum - s.minimum)
              for s, f in zip(message.signals, fraction, strict=False)}
    got_name, decoded = decode(database, encode(database, name, values))
    assert got_name == name
    for signal in message.signals:
        assert_allclose(decoded[signal.name], values[signal.name], rtol=0,
                        atol=signal.scale / 2 + 1e-12)


def test_status_round_trip_counters_and_flags(database) -> None:
    values = {"AliveCounter": 255, "BrakeAccepted": 65535, "BrakeRejected": 3,
              "FramesMalformed": 7, "OutputOn": 1, "SupplyOn": 0, "Tripped": 1,
              "LastBrakeRejected": 1}
    _, decoded = decode(database, encode(database, STATUS, values))
    assert decoded == {k: float(v) for k, v in values.items()}


def test_readings_outside_a_signal_range_saturate(database) -> None:
    _, decoded = decode(database, encode(database, TORQUE,
                                         {"Torque": 5.0, "Brake": -1.0, "Power": -100.0}))
    assert_allclose([decoded["Torque"], decoded["Brake"], decoded["Power"]],
                    [3.2767, 0.0, -32.768], atol=1e-9)


def test_a_value_that_is_not_finite_or_missing_is_refused(database) -> None:
    with pytest.raises(CanFrameError, match="not finite"):
        encode(database, SPEED, {"Speed": float(np.nan)})
    with pytest.raises(CanFrameError, match="Power"):
        encode(database, TORQUE, {"Torque": 0.0, "Brake": 0.0})


@pytest.mark.parametrize("frame, reason", [
    (can.Message(arbitration_id=0x100, data=b"\x01", is_extended_id=False), "data bytes"),
    (can.Message(arbitration_id=0x100, data=b"\x01\x02\x03", is_extended_id=False),
     "data bytes"),
    (can.Message(arbitration_id=0x100, is_remote_frame=True, dlc=2, is_extended_id=False),
     "not a data frame"),
    (can.Message(arbitration_id=0x100, data=b"\x01\x02", is_extended_id=True),
     "identifier kind"),
    (can.Message(arbitration_id=0x7FF, data=b"\x01\x02", is_extended_id=False), "0x7FF"),
])
def test_decode_refuses_frames_that_are_not_exactly_a_bench_message(database, frame,
                                                                    reason: str) -> None:
    with pytest.raises(CanFrameError, match=reason):
        decode(database, frame)
