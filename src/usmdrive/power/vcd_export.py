"""Gate signals of a recorded window as a value change dump (pyvcd), one tick per clock."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from vcd import VCDWriter

from usmdrive.power.pwm import CHANNELS

GATES = ("a_hi", "a_lo", "b_hi", "b_lo")


def write_gates_vcd(
    path: Path,
    edges: Iterable[tuple[int, int, int, bool]],
    clock_hz: float,
    *,
    end_tick: int | None = None,
    date: str | None = None,
) -> None:
    """Write gate transitions ``(tick, channel, gate, level)`` to a VCD file.

    The timescale is the FPGA clock period, so dead time shows as whole ticks between a
    high gate falling and its leg's low gate rising. Time 0 is tick 0 of the run (the
    origin of the scope's ``t_s`` column): a window recorded after settling starts with
    every gate's level at its first tick, each gate unknown (``x``) before it.

    Parameters
    ----------
    path : Path
        The file written.
    edges : iterable of (int, int, int, bool)
        Clock tick, channel index, gate index (:data:`GATES`) and level of each change.
    clock_hz : float
        FPGA clock, Hz; its period must be a whole number of ns.
    end_tick : int, optional
        Tick at which the recording ends (the dump's last time stamp); default the last
        edge.
    date : str, optional
        The ``$date`` of the dump (when it was recorded); default none written.
    """
    period_ns = 1e9 / clock_hz
    if abs(period_ns - round(period_ns)) > 1e-9 or round(period_ns) < 1:
        raise ValueError(f"clock period {period_ns} ns is not a whole number of ns")
    ordered = sorted(edges)
    if end_tick is not None and ordered and end_tick < ordered[-1][0]:
        raise ValueError(f"end tick {end_tick} is before the last edge ({ordered[-1][0]})")
    with open(path, "w", encoding="ascii") as fh:
        writer = VCDWriter(
            fh,
            timescale=f"{round(period_ns)} ns",
            date=date,
            comment="usmdrive PWM gates, one time unit per FPGA clock tick "
            "from the start of the run",
        )
        wires = {}
        for c, name in enumerate(CHANNELS):
            for g, gate in enumerate(GATES):
                wires[c, g] = writer.register_var(f"pwm.{name}", gate, "wire", size=1)
        for tick, c, g, level in ordered:
            writer.change(wires[c, g], tick, 1 if level else 0)
        writer.close(end_tick)
