"""Parameters of the controller firmware and the bench around the motor."""

from __future__ import annotations

from dataclasses import dataclass

from usmdrive.params.schema import param


@dataclass(frozen=True)
class FirmwareParams:
    """FPGA control logic.

    Attributes
    ----------
    control_period_s : float
        Period of the control logic (sequencer, protection, feed-forward update), s.
    sensor_poll_s : float
        Interval between I2C polls of each current sensor, s.
    sensor_config : int
        Value written to the INA226 configuration register at start-up.
    trip_current_a : float
        12 V supply current of one vibrator's bridges that trips the protection, A.
    undervoltage_v : float
        12 V bus voltage below which the bridges are held off (error 106), V.
    undervoltage_s : float
        How long the bus must stay below ``undervoltage_v`` before that happens, s.
    open_group_admittance_s : float
        At full drive, a piezo group drawing less than this times the peak voltage the
        board senses on it counts as disconnected (error 107), S.
    voltage_sense_floor_v : float
        Peak piezo voltage below which the board's voltage sense reads nothing
        (an open-group judgement needs more), V.
    open_group_s : float
        How long a group must stay below that bound before it is reported, s.
    sensor_frozen_polls : int
        Consecutive identical current readings of a sensor, with the output on, that
        count as a frozen sensor (error 105); 0 disables the check.
    i2c_recovery_attempts : int
        Bus-recovery sequences (nine SCL clocks and a STOP) tried per poll when SDA is
        found held low, before the poll is given up.
    feed_forward_amplitude_tol : float
        Relative change of the requested amplitude that redoes the feed-forward.
    feed_forward_load_tol : float
        Relative change of the estimated motional currents that redoes the
        feed-forward (a change of the motor's load).
    loop_settle_s : float
        Time the registers are held before the amplitude loop judges the voltage, s.
    loop_hysteresis_counts : float
        Amplitude error, in counts of the ideal bridge's law, within which the loop
        leaves a pulse width alone.
    loop_authority : float
        Largest relative amplitude change the loop may make against the feed-forward.
    loop_redo : float
        Relative amplitude error of a settled group past which the feed-forward is
        redone rather than trimmed.
    loop_phase_deg : float
        Phase error of a settled group past which the feed-forward is redone, degrees.
    ramp_track_tol : float
        Relative amplitude error of a group during a soft start or stop that
        re-anchors the ramp on a full feed-forward.
    ramp_track_floor_v : float
        Smallest amplitude error that re-anchors the ramp, V peak.
    ramp_track_deg : float
        Phase error of a group during a soft start or stop that re-anchors the ramp,
        degrees.
    """

    control_period_s: float = param(
        "s",
        "design choice: 1 kHz control loop",
        "control period",
        low=1e-5,
        low_open=False,
        high=0.1,
    )
    sensor_poll_s: float = param(
        "s", "design choice: just above one INA226 cycle", "I2C poll interval", low=1e-4, high=1.0
    )
    sensor_config: int = param(
        "1",
        "INA226 datasheet: AVG=1, 1.1 ms shunt and bus, continuous",
        "INA226 configuration register",
        low=0,
        high=0xFFFF,
    )
    trip_current_a: float = param(
        "A",
        "assumed: above the full-width supply current",
        "overcurrent trip level per vibrator",
        low=0.0,
        low_open=True,
        high=100.0,
    )
    undervoltage_v: float = param(
        "V",
        "assumed: gate-driver undervoltage lockout, 12 V bus less 1/4",
        "bus undervoltage threshold",
        low=0.0,
        high=100.0,
    )
    undervoltage_s: float = param(
        "s",
        "design choice: five control periods, longer than the "
        "one-period gap when the hard switch closes",
        "undervoltage debounce",
        low=0.0,
        high=1.0,
    )
    open_group_admittance_s: float = param(
        "S",
        "assumed: a fifth of omega*C0 at 40 kHz (2.5 mS); a connected group draws at "
        "least 0.9 omega*C0 |V| over 40-60 kHz",
        "open piezo group current bound per volt",
        low=0.0,
        high=1.0,
    )
    voltage_sense_floor_v: float = param(
        "V",
        "assumed: a 10-bit sense of a 400 V range resolves about 0.4 V",
        "piezo voltage sense floor",
        low=0.0,
        high=100.0,
    )
    open_group_s: float = param(
        "s", "design choice: ten control periods", "open piezo group debounce", low=0.0, high=1.0
    )
    sensor_frozen_polls: int = param(
        "1",
        "assumed: 2 LSB rms shunt noise makes 16 equal readings in a row about 1e-11 likely",
        "identical readings that mean a frozen sensor",
        low=0,
        high=100000,
    )
    i2c_recovery_attempts: int = param(
        "1",
        "design choice: NXP UM10204 3.1.16 bus clear, three tries",
        "I2C bus-recovery sequences per poll",
        low=0,
        high=100,
    )
    feed_forward_amplitude_tol: float = param(
        "1",
        "design choice: well inside the amplitude loop's redo threshold (loop_redo)",
        "amplitude change that redoes the feed-forward",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    feed_forward_load_tol: float = param(
        "1",
        "design choice: a change of the motor's load, not the current detection's noise",
        "motional-current change that redoes the feed-forward",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    loop_settle_s: float = param(
        "s",
        "design choice: several envelope time constants (0.2-0.3 ms) of the modes",
        "amplitude loop settling time",
        low=0.0,
        high=1.0,
    )
    loop_hysteresis_counts: float = param(
        "1",
        "design choice: above half a count, so a width does not toggle with its neighbour",
        "amplitude loop hysteresis",
        low=0.5,
        low_open=True,
        high=10.0,
    )
    loop_authority: float = param(
        "1",
        "design choice: the loop trims the feed-forward's drift, it does not replace it",
        "amplitude loop authority",
        low=0.0,
        high=1.0,
    )
    loop_redo: float = param(
        "1",
        "design choice: beyond a few trims",
        "amplitude error that redoes the feed-forward",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    loop_phase_deg: float = param(
        "deg",
        "design choice: the loop trims widths only; the feed-forward sets the phases",
        "phase error that redoes the feed-forward",
        low=0.0,
        low_open=True,
        high=180.0,
    )
    ramp_track_tol: float = param(
        "1",
        "fit: the envelope and switch-exact engines' soft-start agreement (docs/decisions.md)",
        "ramp tracking amplitude tolerance",
        low=0.0,
        low_open=True,
        high=1.0,
    )
    ramp_track_floor_v: float = param(
        "V",
        "design choice: the voltage sense's resolution at the ramp's foot",
        "ramp tracking amplitude floor",
        low=0.0,
        high=100.0,
    )
    ramp_track_deg: float = param(
        "deg",
        "fit: the envelope and switch-exact engines' soft-start agreement (docs/decisions.md)",
        "ramp tracking phase tolerance",
        low=0.0,
        low_open=True,
        high=180.0,
    )


@dataclass(frozen=True)
class BenchParams:
    """The test bench around the motor.

    Attributes
    ----------
    ambient_temp_c : float
        Ambient temperature of the bench, °C.
    """

    ambient_temp_c: float = param(
        "degC", "assumed: laboratory", "ambient temperature", low=-40.0, high=100.0
    )
