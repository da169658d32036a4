"""Run the switch-exact chain from rest and record a window (what ``usmdrive scope`` does)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from usmdrive.errors import UsageError
from usmdrive.modes import Direction, Mode
from usmdrive.params import Params
from usmdrive.power.envelope import EnvelopeChain, FeedForward
from usmdrive.power.load import LinearBvdLoad, PiezoLoad
from usmdrive.power.pwm import period_counts_for, produced_frequency
from usmdrive.power.switch_exact import SwitchChain, Waveforms

#: periods between two updates of the load's contact reaction while settling
LOAD_UPDATE_PERIODS = 16
#: most samples a recorded window may hold (raise --stride for longer windows)
MAX_SAMPLES = 500_000


@dataclass(frozen=True)
class ScopeSettings:
    """Drive setting of one scope run.

    Attributes
    ----------
    mode, direction : Mode, Direction
    frequency_hz : float
        Requested drive frequency (quantised to the PWM clock), Hz.
    phase_deg : float
        phi of A', B' against A, B, degrees.
    volt_pp : float
        Target piezo amplitude, peak to peak, V.
    settle_s, window_s : float
        Time with the output on before recording, and the recorded window, s.
    stride_ticks : int
        Sample every this many FPGA clock ticks.
    """

    mode: Mode
    direction: Direction
    frequency_hz: float
    phase_deg: float
    volt_pp: float
    settle_s: float
    window_s: float
    stride_ticks: int = 1

    def check(self) -> None:
        """Refuse settings outside what the drive supports (UsageError)."""
        if not 40e3 <= self.frequency_hz <= 60e3:
            raise UsageError(f"--freq must be in 40000..60000 Hz, got {self.frequency_hz:g}")
        if not -180.0 <= self.phase_deg <= 180.0:
            raise UsageError(f"--phase must be in -180..180 deg, got {self.phase_deg:g}")
        if not 0.0 <= self.volt_pp <= 350.0:
            raise UsageError(f"--volt must be in 0..350 Vpp, got {self.volt_pp:g}")
        if not 0.0 <= self.settle_s <= 10.0:
            raise UsageError(f"--settle must be in 0..10 s, got {self.settle_s:g}")
        if not 0.0 < self.window_s <= 0.02:
            raise UsageError(f"--window must be in (0, 0.02] s, got {self.window_s:g}")
        if not 1 <= self.stride_ticks <= 1000:
            raise UsageError(f"--stride must be in 1..1000 ticks, got {self.stride_ticks}")


@dataclass(frozen=True)
class ScopeResult:
    """A recorded window and the registers that produced it."""

    waveforms: Waveforms
    feed_forward: FeedForward
    produced_hz: float


def recorded_ticks(window_s: float, frequency_hz: float, clock_hz: float) -> int:
    """Clock ticks a window of ``window_s`` s records: whole PWM periods, rounded up."""
    n = period_counts_for(frequency_hz, clock_hz)
    return max(1, math.ceil(window_s / (n / clock_hz))) * n


def check_recording(settings: ScopeSettings, clock_hz: float) -> None:
    """Validate the settings and the recording's size (raise UsageError)."""
    settings.check()
    ticks = recorded_ticks(settings.window_s, settings.frequency_hz, clock_hz)
    samples = math.ceil(ticks / settings.stride_ticks)
    if samples > MAX_SAMPLES:
        raise UsageError(f"--window {settings.window_s:g} s at --stride {settings.stride_ticks} "
                         f"is {samples:.0f} samples (at most {MAX_SAMPLES}); raise --stride")


def run_scope(params: Params, settings: ScopeSettings,
              load: PiezoLoad | None = None) -> ScopeResult:
    """Drive from rest at the setting (feed-forward registers, hard start) and record.

    Parameters
    ----------
    params : Params
        Parameter set.
    settings : ScopeSettings
        Drive setting and timing.
    load : PiezoLoad, optional
        Mechanical side; default the linear BVD branches.
    """
    load = LinearBvdLoad(params) if load is None else load
    pwm = params.power.pwm
    check_recording(settings, pwm.clock_hz)
    n = period_counts_for(settings.frequency_hz, pwm.clock_hz)
    bus = params.power.bridge.bus_voltage_v
    envelope = EnvelopeChain(params.power, load.bvd())
    ff = envelope.linear_feed_forward(settings.mode, settings.direction, settings.volt_pp / 2.0,
                                      settings.phase_deg, n, bus)
    chain = SwitchChain(params, loads=load.bvd(), registers=ff.registers)
    period_s = n / pwm.clock_hz
    settle = round(settings.settle_s / period_s)
    while settle > 0:
        step = min(LOAD_UPDATE_PERIODS, settle)
        rec = chain.advance(step)
        chain.set_contact_emf(load.contact_emf(chain.time_s, rec.i_motional[-1]))
        settle -= step
    window = recorded_ticks(settings.window_s, settings.frequency_hz, pwm.clock_hz) // n
    waves = chain.record(window, settings.stride_ticks)
    return ScopeResult(waves, ff, produced_frequency(n, pwm.clock_hz))
