"""Benchmarks of the power chain, each returning a plain dict (for ``usmdrive bench``)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from usmdrive.modes import Direction, Mode
from usmdrive.params import Params, load
from usmdrive.power.envelope import EnvelopeChain
from usmdrive.power.pwm import channel_settings, period_counts_for
from usmdrive.power.switch_exact import SwitchChain

#: operating points the fidelity benchmarks compare at: mode, direction, Hz, deg, Vpp
FIDELITY_POINTS = (
    (Mode.DUAL, Direction.FWD, 47500.0, 30.0, 300.0),
    (Mode.STAT, Direction.FWD, 46000.0, 0.0, 300.0),
    (Mode.ROT, Direction.REV, 49500.0, 0.0, 300.0),
    (Mode.DIFF, Direction.FWD, 48000.0, -60.0, 200.0),
)


def _steady_chain(params: Params, mode: Mode, direction: Direction, frequency_hz: float,
                  phase_deg: float, volt_pp: float) -> tuple[SwitchChain, EnvelopeChain, Any]:
    envelope = EnvelopeChain.from_params(params)
    n = period_counts_for(frequency_hz, params.power.pwm.clock_hz)
    ff = envelope.linear_feed_forward(mode, direction, volt_pp / 2.0, phase_deg, n,
                                      params.power.bridge.bus_voltage_v)
    return SwitchChain(params, registers=ff.registers), envelope, ff


def switch_rtf(sim_seconds: float = 1.0, periods_per_call: int = 64,
               params: Params | None = None) -> dict[str, Any]:
    """Real-time factor of the switch-exact chain, all four bridges, one core.

    DUAL at 300 Vpp, 47.5 kHz, steady state after a 20 ms settle; the chain is advanced
    ``periods_per_call`` periods per call (the rate an engine would update the contact
    reaction at) with per-period phasors computed throughout.

    Returns
    -------
    dict
        ``rtf`` (simulated s per wall s), ``sim_seconds``, ``wall_seconds``,
        ``periods``, ``periods_per_call``.
    """
    params = load() if params is None else params
    chain, _, _ = _steady_chain(params, Mode.DUAL, Direction.FWD, 47500.0, 30.0, 300.0)
    period_s = chain.pwm.registers.period_counts * chain.tick_s
    chain.advance(round(0.02 / period_s))
    periods = round(sim_seconds / period_s)
    begin = time.perf_counter()
    left = periods
    while left > 0:
        step = min(periods_per_call, left)
        chain.advance(step)
        left -= step
    wall = time.perf_counter() - begin
    sim = periods * period_s
    return {"rtf": sim / wall, "sim_seconds": sim, "wall_seconds": wall, "periods": periods,
            "periods_per_call": periods_per_call}


def fidelity_errors(params: Params | None = None, settle_s: float = 0.03) -> dict[str, Any]:
    """Steady-state agreement of the envelope and switch-exact chains.

    The envelope chain is given the switch-exact run's motional currents (as the plant
    would supply them) and its piezo voltages and bus currents are compared per channel.

    Returns
    -------
    dict
        ``amp_err_pct``, ``phase_err_deg``, ``bus_err_pct`` (worst over the points and
        driven channels) and ``points`` (per-point figures).
    """
    params = load() if params is None else params
    bus_v = params.power.bridge.bus_voltage_v
    rows = []
    for mode, direction, f, phi, vpp in FIDELITY_POINTS:
        chain, envelope, ff = _steady_chain(params, mode, direction, f, phi, vpp)
        period_s = chain.pwm.registers.period_counts * chain.tick_s
        rec = chain.advance(round(settle_s / period_s))
        last = slice(-50, None)
        v_sw = rec.v_piezo[last].mean(axis=0)
        bus_sw = rec.bus_current[last].mean(axis=0)
        state = envelope.solve(ff.registers, bus_v, rec.i_motional[last].mean(axis=0))
        driven = np.array([mode.drives_stator] * 2 + [mode.drives_rotor] * 2)
        v_env, v_sw = state.v_piezo[driven], v_sw[driven]
        amp = 100.0 * np.abs(np.abs(v_env) / np.abs(v_sw) - 1.0)
        phase = np.abs(np.degrees(np.angle(v_env / v_sw)))
        bus = 100.0 * np.abs(state.bus_current[driven] / bus_sw[driven] - 1.0)
        rows.append({"mode": mode.value, "direction": direction.value, "frequency_hz": f,
                     "amp_err_pct": float(amp.max()), "phase_err_deg": float(phase.max()),
                     "bus_err_pct": float(bus.max())})
    return {"amp_err_pct": max(r["amp_err_pct"] for r in rows),
            "phase_err_deg": max(r["phase_err_deg"] for r in rows),
            "bus_err_pct": max(r["bus_err_pct"] for r in rows), "points": rows}


def fidelity_amp_err_pct(params: Params | None = None) -> dict[str, Any]:
    """Worst steady-state piezo amplitude disagreement between the fidelities, %."""
    out = fidelity_errors(params)
    return {"amp_err_pct": out["amp_err_pct"], "points": out["points"]}


def fidelity_phase_err_deg(params: Params | None = None) -> dict[str, Any]:
    """Worst steady-state piezo phase disagreement between the fidelities, degrees."""
    out = fidelity_errors(params)
    return {"phase_err_deg": out["phase_err_deg"], "points": out["points"]}


def fidelity_amplitude_sweep(params: Params | None = None, frequency_hz: float = 47500.0,
                             fractions: tuple[float, ...] = tuple(np.linspace(0.05, 1.0, 20)),
                             settle_s: float = 0.06,
                             average_periods: int = 50) -> dict[str, Any]:
    """Steady-state fidelity disagreement across drive amplitudes (DUAL, phi = 30 deg).

    At small pulse widths the bridge current crosses zero inside dead times, and stays
    at zero where the primary voltage lies between the two diode levels. The switch-exact
    chain commutates at the crossing itself; on a tick-by-tick sign rule it had no single
    periodic pattern there (a tick's diodes alternated from period to period, about
    0.1 V on the piezo), which ``cycle_pct_of_150v`` would show. Both sides are the mean
    over the last ``average_periods`` periods (the switch-exact chain's piezo voltage and, as the
    plant would supply it, its motional current).

    Returns
    -------
    dict
        ``rows``: per fraction of the 300 Vpp target, the worst amplitude error in % of
        that channel's amplitude and in % of 150 V, and ``cycle_pct_of_150v``, the
        switch-exact chain's largest period-to-period excursion from its mean;
        ``worst_pct_of_full_scale``.
    """
    params = load() if params is None else params
    bus_v = params.power.bridge.bus_voltage_v
    chain0, envelope, ff = _steady_chain(params, Mode.DUAL, Direction.FWD, frequency_hz, 30.0,
                                         300.0)
    n = ff.registers.period_counts
    period_s = n * chain0.tick_s
    rows = []
    for frac in fractions:
        widths = [round(n / np.pi * np.arcsin(frac * np.sin(np.pi * w / n)))
                  for w in ff.width_counts]
        regs = channel_settings(Mode.DUAL, Direction.FWD, widths, 30.0, n,
                                dead_counts=ff.registers.dead_counts, trim_counts=ff.trim_counts)
        chain = SwitchChain(params, registers=regs)
        rec = chain.advance(max(round(settle_s / period_s), average_periods))
        last = slice(-average_periods, None)
        v_sw = rec.v_piezo[last].mean(axis=0)
        state = envelope.solve(regs, bus_v, rec.i_motional[last].mean(axis=0))
        err = np.abs(state.v_piezo - v_sw)
        cycle = np.abs(rec.v_piezo[last] - v_sw).max()
        rows.append({"fraction": float(frac), "amplitude_v": np.abs(v_sw).round(2).tolist(),
                     "err_pct": float((err / np.abs(v_sw)).max() * 100),
                     "err_pct_of_150v": float(err.max() / 1.5),
                     "cycle_pct_of_150v": float(cycle / 1.5)})
    return {"rows": rows, "worst_pct_of_full_scale": max(r["err_pct_of_150v"] for r in rows)}


def fidelity_soft_start(params: Params | None = None, mode: Mode = Mode.DUAL,
                        ramp_s: float = 0.004, hold_s: float = 0.003,
                        rewrite_periods: int = 2, frequency_hz: float = 47500.0,
                        phase_deg: float = 30.0, volt_pp: float = 300.0,
                        phase_floor: float = 0.05,
                        relative_floor: float = 0.2) -> dict[str, Any]:
    """Agreement of the envelope and switch-exact chains through a soft start from rest.

    The switch-exact chain starts from rest with every bridge off; the registers are
    rewritten every ``rewrite_periods`` periods with pulse widths whose ideal
    fundamental ``sin(π w / N)`` rises linearly to the full-amplitude feed-forward's
    over ``ramp_s`` (trims kept), then held for ``hold_s``. The envelope chain is
    stepped one PWM period at a time with the same registers and the switch-exact
    chain's motional currents of that period (as the plant would supply them).

    Compared per period and driven channel: the switch-exact chain's fundamental phasor
    of the piezo voltage over the period, ``(2/T) ∫ v(t) e^{-jθ} dt`` with θ from 0 at
    the period start (the exact integral of its piecewise solution), against the
    envelope's demodulation over the same period (its amplitudes' mean plus the image
    of their fast part).

    Parameters
    ----------
    mode : Mode
        Drive mode (channels not driven are not compared).
    ramp_s, hold_s : float
        Ramp time and the hold after it, s.
    rewrite_periods : int
        Periods between register writes.
    frequency_hz, phase_deg, volt_pp : float
        Drive frequency (Hz), phi (degrees) and the amplitude ramped to (V peak to peak).
    phase_floor : float
        Phase errors count where the amplitude is at least this fraction of full scale.
    relative_floor : float
        Errors relative to the instantaneous amplitude count above this fraction.

    Returns
    -------
    dict
        ``worst_pct_of_full_scale`` (largest ``|v_env - v_sw|`` in % of ``volt_pp / 2``)
        and ``at_ramp_fraction`` where it occurs (time over ``ramp_s``);
        ``worst_phase_deg`` / ``phase_at_ramp_fraction`` above ``phase_floor``;
        ``worst_relative_pct`` / ``relative_at_ramp_fraction`` above ``relative_floor``;
        after the ramp (its last 20 periods) ``end_pct_of_full_scale`` and
        ``bus_end_pct`` (bus current, relative).
    """
    params = load() if params is None else params
    bus_v = params.power.bridge.bus_voltage_v
    envelope = EnvelopeChain.from_params(params)
    n = period_counts_for(frequency_hz, params.power.pwm.clock_hz)
    ff = envelope.linear_feed_forward(mode, Direction.FWD, volt_pp / 2.0, phase_deg, n, bus_v)
    chain = SwitchChain(params)  # from rest, all bridges off
    period_s = n * chain.tick_s
    ramp_periods = round(ramp_s / period_s)
    total = ramp_periods + round(hold_s / period_s)
    v_sw, v_env, b_sw, b_env, time_frac = [], [], [], [], []
    for k in range(0, total, rewrite_periods):
        frac = min(1.0, (k + rewrite_periods) / ramp_periods)
        widths = [round(n / np.pi * np.arcsin(frac * np.sin(np.pi * w / n)))
                  for w in ff.width_counts]
        regs = channel_settings(mode, Direction.FWD, widths, phase_deg, n,
                                dead_counts=ff.registers.dead_counts, trim_counts=ff.trim_counts)
        chain.write(regs)
        rec = chain.advance(rewrite_periods)
        for j in range(rewrite_periods):
            state = envelope.step(rec.period_s[j], regs, bus_v, rec.i_motional[j])
            v_sw.append(rec.v_piezo[j])
            v_env.append(state.v_piezo)
            b_sw.append(rec.bus_current[j])
            b_env.append(state.bus_current)
            time_frac.append((k + j + 1) / ramp_periods)
    driven = np.array([mode.drives_stator] * 2 + [mode.drives_rotor] * 2)
    sw, env = np.array(v_sw)[:, driven], np.array(v_env)[:, driven]
    frac_t = np.array(time_frac)
    full = volt_pp / 2.0
    err = np.abs(env - sw)
    amp = np.abs(sw)
    ramp = frac_t <= 1.0

    def worst(values: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
        masked = np.where(mask, values, -np.inf)
        i = int(np.argmax(masked.max(axis=1)))
        return float(masked[i].max()), float(frac_t[i])

    big = amp > 0.0
    phase = np.degrees(np.abs(np.angle(np.where(big, env, 1.0) / np.where(big, sw, 1.0))))
    abs_worst, abs_at = worst(err / full, np.ones_like(err, bool))
    ph_worst, ph_at = worst(phase, amp >= phase_floor * full)
    rel_worst, rel_at = worst(err / np.where(big, amp, 1.0), amp >= relative_floor * full)
    end = slice(-20, None)
    bus_sw, bus_env = np.array(b_sw)[end][:, driven], np.array(b_env)[end][:, driven]
    return {"mode": mode.value, "ramp_s": ramp_s,
            "worst_pct_of_full_scale": 100.0 * abs_worst, "at_ramp_fraction": abs_at,
            "worst_phase_deg": ph_worst, "phase_at_ramp_fraction": ph_at,
            "worst_relative_pct": 100.0 * rel_worst, "relative_at_ramp_fraction": rel_at,
            "during_ramp_pct_of_full_scale": float(100.0 * err[ramp].max() / full),
            "end_pct_of_full_scale": float(100.0 * err[end].max() / full),
            "bus_end_pct": float(100.0 * np.abs(bus_env / bus_sw - 1.0).max()),
            "end_amplitude_v": float(amp[-1].min())}
