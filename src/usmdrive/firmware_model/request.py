"""What the sequencer asks of the bridges each control period."""

from __future__ import annotations

from dataclasses import dataclass

from usmdrive.modes import Direction, Mode


@dataclass(frozen=True)
class BridgeRequest:
    """What the bridges must produce this control period.

    Attributes
    ----------
    mode, direction : Mode, Direction
        Channels driven and wave directions.
    amplitude_vpp : float
        Target piezo amplitude now (the ramp's level times VOLT), V peak to peak.
    frequency_hz : float
        Requested frequency, Hz (quantised by the PWM).
    phase_deg : float
        φ, degrees.
    supply_on : bool
        State of the 12 V hard switch.
    """

    mode: Mode
    direction: Direction
    amplitude_vpp: float
    frequency_hz: float
    phase_deg: float
    supply_on: bool
