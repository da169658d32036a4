"""Which published experiment a sweep repeats, and its points (Dong & Xu 2023).

The published figures are at 300 Vpp and 150 N preload, waves in the forward
direction, φ at its best in dual drive; the stator alone at 47.5 kHz, the rotor alone
at 48.0 kHz, dual at 47.5 kHz. A sweep run under those conditions is overlaid with the
published points; any other sweep has none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from usmdrive.modes import Direction, Mode
from usmdrive.plant import RPM_PER_RAD_S
from usmdrive.plant.published import (
    BEST_FREQUENCY_HZ,
    DUAL,
    NO_LOAD_SPEED,
    ROTOR,
    STALL_TORQUE,
    STATOR,
    TORQUES,
)

#: drive amplitude of the published experiments, Vpp
VPP = 300.0
#: preload of the published experiments, N
PRELOAD_N = 150.0
#: mode -> (key in the published tables, drive frequency Hz, speeds rpm at TORQUES)
LOAD_TABLES: dict[Mode, tuple[str, float, tuple[float, ...]]] = {
    Mode.STAT: ("stator", 47500.0, STATOR),
    Mode.ROT: ("rotor", BEST_FREQUENCY_HZ["rotor"], ROTOR),
    Mode.DUAL: ("dual", 47500.0, DUAL),
}
#: mode -> key of the published best frequency and no-load speed
FREQ_KEYS = {Mode.STAT: "stator", Mode.ROT: "rotor"}


@dataclass(frozen=True)
class Conditions:
    """The conditions a sweep ran under (what decides whether it repeats the paper).

    Attributes
    ----------
    mode : Mode
        Operating mode.
    vpp : float
        Drive amplitude, Vpp.
    preload_n : float
        Axial preload, N.
    direction : Direction
        Wave direction.
    phase_default : bool
        Whether φ was left at the motor's best phase.
    """

    mode: Mode
    vpp: float
    preload_n: float
    direction: Direction = Direction.FWD
    phase_default: bool = True

    def published(self) -> bool:
        """Whether these are the paper's bench conditions."""
        phase_ok = self.phase_default or self.mode not in (Mode.DUAL, Mode.DIFF)
        return (math.isclose(self.vpp, VPP) and math.isclose(self.preload_n, PRELOAD_N)
                and self.direction is Direction.FWD and phase_ok)


@dataclass(frozen=True)
class Overlay:
    """Published points to draw over a sweep.

    Attributes
    ----------
    x, y : tuple of float
        The points (x in the sweep's unit; y rpm or W).
    label : str
        Legend text.
    """

    x: tuple[float, ...]
    y: tuple[float, ...]
    label: str


def load_overlay(cond: Conditions, freq_hz: float) -> Overlay | None:
    """The published speed–torque points for a load sweep, if it repeats one."""
    entry = LOAD_TABLES.get(cond.mode)
    if entry is None or not cond.published() or not math.isclose(freq_hz, entry[1]):
        return None
    key, _, speeds = entry
    return Overlay(TORQUES, speeds, f"Dong & Xu 2023 ({key})")


def power_overlay(cond: Conditions, freq_hz: float) -> Overlay | None:
    """Published output power P = T·ω from the load table, if the sweep repeats one."""
    speeds = load_overlay(cond, freq_hz)
    if speeds is None:
        return None
    power = tuple(t * n / RPM_PER_RAD_S for t, n in zip(speeds.x, speeds.y, strict=True))
    return Overlay(speeds.x, power, speeds.label.replace(")", ", T·ω of the load table)"))


def stall_overlay(cond: Conditions) -> float | None:
    """Published stall torque (N·m) of the mode, if the conditions are the paper's."""
    entry = LOAD_TABLES.get(cond.mode)
    if entry is None or not cond.published():
        return None
    return STALL_TORQUE[entry[0]]


def freq_overlay(cond: Conditions, torque_nm: float) -> Overlay | None:
    """The published best frequency and its no-load speed for a frequency sweep."""
    key = FREQ_KEYS.get(cond.mode)
    if key is None or not cond.published() or torque_nm != 0.0:
        return None
    return Overlay((BEST_FREQUENCY_HZ[key],), (NO_LOAD_SPEED[key],),
                   f"Dong & Xu 2023: best frequency, max speed ({key})")
