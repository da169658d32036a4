"""Switch-exact chain: the published operating point, fidelity agreement, energy, VCD."""

import math

import numpy as np
import pytest
from scipy.integrate import simpson
from scipy.linalg import expm

from usmdrive.modes import Direction, Mode
from usmdrive.power import bench
from usmdrive.power.bridge import BridgeTopology
from usmdrive.power.envelope import EnvelopeChain
from usmdrive.power.pwm import channel_settings, period_counts_for
from usmdrive.power.switch_exact import N_AUG, SwitchChain
from usmdrive.power.vcd_export import write_gates_vcd

SETTLE_PERIODS = 1500  # ~32 ms: seven L-C0 ring-down time constants


def _driven(published, mode=Mode.DUAL, direction=Direction.FWD, freq=47500.0, phi=30.0, vpp=300.0):
    env = EnvelopeChain.from_params(published)
    n = period_counts_for(freq, published.power.pwm.clock_hz)
    ff = env.linear_feed_forward(
        mode, direction, vpp / 2, phi, n, published.power.bridge.bus_voltage_v
    )
    return SwitchChain(published, registers=ff.registers), env, ff


def _harmonics(wave: np.ndarray, count: int = 40) -> np.ndarray:
    """Complex harmonic amplitudes 0..count of one period sampled at every clock tick."""
    return 2.0 * np.fft.rfft(wave)[: count + 1] / len(wave)


@pytest.fixture(scope="module")
def dual_period(published):
    chain, _, ff = _driven(published)
    rec = chain.advance(SETTLE_PERIODS)
    waves = chain.record(1, stride_ticks=1)
    return rec, waves, ff


def test_dual_300vpp_at_47k5_amplitude_phases_and_thd(dual_period) -> None:
    rec, waves, ff = dual_period
    assert not any(ff.clamped)
    n = ff.registers.period_counts
    assert waves.v_piezo.shape == (n, 4)
    h = np.stack([_harmonics(waves.v_piezo[:, c]) for c in range(4)])
    fund = h[:, 1]
    np.testing.assert_allclose(np.abs(fund), 150.0, rtol=0.03)
    np.testing.assert_allclose(np.angle(fund[1] / fund[0], deg=True), 90.0, atol=1.0)
    np.testing.assert_allclose(np.angle(fund[2] / fund[0], deg=True), 30.0, atol=1.0)
    np.testing.assert_allclose(np.angle(fund[3] / fund[2], deg=True), 90.0, atol=1.0)
    # A = V sin(theta): phasor -j V
    np.testing.assert_allclose(np.angle(fund[0], deg=True), -90.0, atol=1.0)
    thd = np.sqrt(np.sum(np.abs(h[:, 2:]) ** 2, axis=1)) / np.abs(fund)
    print(f"THD of A, B, A', B' up to the 40th harmonic: {np.round(100 * thd, 2)} %")
    assert np.all(thd < 0.10)
    # the per-period demodulation reports the same fundamental
    np.testing.assert_allclose(rec.v_piezo[-1], fund, rtol=2e-3)


def test_rev_flips_b(published) -> None:
    chain, _, _ = _driven(published, direction=Direction.REV, phi=0.0)
    rec = chain.advance(600)
    v = rec.v_piezo[-1]
    np.testing.assert_allclose(np.angle(v[1] / v[0], deg=True), -90.0, atol=1.0)
    np.testing.assert_allclose(np.angle(v[3] / v[2], deg=True), -90.0, atol=1.0)


def test_stat_leaves_the_rotor_bridges_off(published) -> None:
    chain, _, _ = _driven(published, mode=Mode.STAT, phi=0.0)
    rec = chain.advance(600)
    np.testing.assert_allclose(np.abs(rec.v_piezo[-1, :2]), 150.0, rtol=0.03)
    assert np.all(np.abs(rec.v_piezo[-1, 2:]) < 1e-9)
    assert np.all(rec.bus_current[-1, 2:] == 0.0)


def test_open_hard_switch_removes_the_drive(published) -> None:
    chain, _, _ = _driven(published)
    chain.bus_on = False
    rec = chain.advance(600)
    assert np.all(np.abs(rec.v_piezo[-1]) < 1.0)  # only body-diode drops drive it
    assert np.all(np.abs(rec.bus_current[-1]) < 1e-3)


def test_segment_maps_are_the_exact_solution(published) -> None:
    chain, _, _ = _driven(published)
    circuit = chain.circuits[0]
    topo = BridgeTopology(12.0, 2, 1, 0)
    n, length = 2105, 733
    e, f = circuit.segment_map(topo, length, n)
    m = circuit.generator(topo)
    tau = length * circuit.tick_s
    np.testing.assert_allclose(e, expm(m * tau), rtol=1e-9, atol=1e-12 * np.abs(e).max())
    # F = integral of expm((M - j w) s) ds, against Simpson quadrature of the exact solution
    omega = 2 * math.pi / (n * circuit.tick_s)
    x0 = np.zeros(N_AUG)
    x0[[0, 2, 5]] = (0.7, -40.0, 1.0)
    s = np.linspace(0.0, tau, 2001)
    step = expm(m * (s[1] - s[0]))
    states = [x0]
    for _ in s[1:]:
        states.append(step @ states[-1])
    traj = np.array(states) * np.exp(-1j * omega * s)[:, None]
    np.testing.assert_allclose(
        f @ x0, simpson(traj, x=s, axis=0), rtol=1e-6, atol=1e-9 * np.abs(f @ x0).max()
    )


def test_fidelities_agree_in_steady_state(published) -> None:
    out = bench.fidelity_errors(published)
    for row in out["points"]:
        print(row)
    assert out["amp_err_pct"] <= 1.0
    assert out["phase_err_deg"] <= 1.0
    assert out["bus_err_pct"] <= 3.0


@pytest.mark.parametrize(
    ("mode", "ramp_s"),
    [
        (Mode.DUAL, 0.004),
        (Mode.DUAL, 0.04),
        (Mode.STAT, 0.004),
        # the stator groups are the worst in DUAL too (the same registers): measured the same
        pytest.param(Mode.STAT, 0.04, marks=pytest.mark.slow),
    ],
)
def test_fidelities_agree_through_a_soft_start(published, mode, ramp_s) -> None:
    # From rest, registers rewritten every 2 periods on a linear ramp; per period the
    # switch-exact chain's fundamental over the period against the envelope's over the
    # same period (bench.fidelity_soft_start). step() walks its diodes tick by tick with
    # the chain's rule (commutation inside the tick, zero current in the band between
    # the diode levels); solve() is not used. With both on a tick-by-tick sign rule the
    # chain's chatter around a small current's zero rang the network and left 0.20 % of
    # full scale, 0.38 deg and 0.80 % relative; measured now 0.092 % (4 ms) and 0.075 %
    # (40 ms), 0.39 deg, 0.28 % relative.
    out = bench.fidelity_soft_start(
        published,
        mode,
        ramp_s,
        phase_deg=30.0 if mode is Mode.DUAL else 0.0,
        phase_floor=0.05,
        relative_floor=0.15,
    )
    print(out)
    assert out["worst_pct_of_full_scale"] <= 0.15
    assert out["worst_phase_deg"] <= 0.5  # above 5 % of full scale
    assert out["worst_relative_pct"] <= 0.5  # above 15 % of full scale
    assert out["end_pct_of_full_scale"] <= 0.05  # measured 0.03
    assert out["bus_end_pct"] <= 0.5  # measured 0.20
    assert out["end_amplitude_v"] == pytest.approx(150.0, rel=0.03)


def test_power_balance(published) -> None:
    chain, _, _ = _driven(published)
    chain.advance(SETTLE_PERIODS)
    e = chain.energy_balance(20)
    losses = e.switch_loss + e.winding_loss + e.diode_loss
    np.testing.assert_allclose(e.bus, e.piezo + losses + e.stored_change, rtol=0.01)
    # in the periodic steady state the piezo input is what R1 dissipates
    np.testing.assert_allclose(e.piezo, e.motional_loss, rtol=0.01)
    t = 20 * chain.pwm.registers.period_counts * chain.tick_s
    print(
        f"bus power {e.bus / t} W, piezo {e.piezo / t} W, conduction losses "
        f"{losses / t} W, stored change {e.stored_change} J"
    )
    assert np.all(losses > 0) and np.all(e.piezo > 0)


def _parse_vcd(text: str) -> dict[str, list[tuple[int, int]]]:
    names = {}
    scope = None
    for line in text.splitlines():
        if line.startswith("$scope module"):
            scope = line.split()[2]
        elif line.startswith("$var"):
            parts = line.split()
            names[parts[3]] = f"{scope}.{parts[4]}"
    changes: dict[str, list[tuple[int, int]]] = {v: [] for v in names.values()}
    t = 0
    body = text.split("$enddefinitions $end", 1)[1]
    for line in body.splitlines():
        line = line.strip()
        if line.startswith("#"):
            t = int(line[1:])
        elif line and line[0] in "01" and line[1:] in names:
            changes[names[line[1:]]].append((t, int(line[0])))
    return changes


def test_dead_time_is_visible_in_the_vcd(published, tmp_path) -> None:
    chain, _, ff = _driven(published)
    chain.advance(10)
    waves = chain.record(3, stride_ticks=50)
    path = tmp_path / "gates.vcd"
    write_gates_vcd(path, waves.edges, published.power.pwm.clock_hz)
    changes = _parse_vcd(path.read_text())
    d = ff.registers.dead_counts
    assert d == 10
    checked = 0
    for channel in ("A", "B", "Ap", "Bp"):
        for leg in ("a", "b"):
            hi = changes[f"{channel}.{leg}_hi"]
            lo = dict(changes[f"{channel}.{leg}_lo"])
            for t, level in hi:
                if level == 0 and t > 0 and (t + d) in lo:
                    assert lo[t + d] == 1  # low gate rises exactly d ticks later
                    checked += 1
                if level == 0 and t > 0:
                    assert all(not (t < tl < t + d) for tl in lo)  # nothing in between
    assert checked >= 16


def test_single_period_calls_match_block_stepping(published) -> None:
    one, _, _ = _driven(published)
    block, _, _ = _driven(published)
    singles = [one.advance(1) for _ in range(300)]
    together = block.advance(300)
    np.testing.assert_allclose(
        np.concatenate([r.v_piezo for r in singles]), together.v_piezo, rtol=1e-9, atol=1e-9
    )
    np.testing.assert_allclose(
        np.concatenate([r.bus_current for r in singles]),
        together.bus_current,
        rtol=1e-9,
        atol=1e-12,
    )
    np.testing.assert_allclose(one.x, block.x, rtol=1e-9, atol=1e-12)
    assert one.time_s == block.time_s


def test_fidelities_agree_at_small_pulse_widths(published) -> None:
    # At small widths the bridge current crosses zero inside dead times, and stays at zero
    # where the primary voltage lies between the two diode levels; solve() decides each
    # dead tick's share from the exact periodic current and primary voltage. Both sides
    # are means over 50 periods. Measured: at most 0.012 % of full scale over 0.05-0.35;
    # with the chain on a tick-by-tick sign rule its diodes alternated from period to
    # period (a cycle of 0.03-0.06 % of full scale), which the exact commutation does not.
    out = bench.fidelity_amplitude_sweep(published, fractions=(0.05, 0.2, 0.35), settle_s=0.04)
    for row in out["rows"]:
        print(row)
    assert out["worst_pct_of_full_scale"] <= 0.05
    assert max(row["cycle_pct_of_150v"] for row in out["rows"]) <= 0.002  # no cycle


def test_power_balance_through_commutations(published) -> None:
    # At 5 % of full amplitude the rotor groups' currents reach zero inside dead times and
    # stay there (no diode conducting) for about 4 ticks a period: the walk's pieces,
    # fractional ticks included, still account for every joule
    env = EnvelopeChain.from_params(published)
    n = period_counts_for(47500.0, published.power.pwm.clock_hz)
    ff = env.linear_feed_forward(Mode.DUAL, Direction.FWD, 150.0, 30.0, n, 12.0)
    widths = [round(n / np.pi * np.arcsin(0.05 * np.sin(np.pi * w / n))) for w in ff.width_counts]
    regs = channel_settings(
        Mode.DUAL, Direction.FWD, widths, 30.0, n, dead_counts=10, trim_counts=ff.trim_counts
    )
    chain = SwitchChain(published, registers=regs)
    chain.advance(40)
    e = chain.energy_balance(5)
    losses = e.switch_loss + e.winding_loss + e.diode_loss
    # stored_change is the network's and the piezo groups' together, so in a transient
    # the bus pays the losses, R1's and the change of everything stored
    np.testing.assert_allclose(e.bus, losses + e.motional_loss + e.stored_change, rtol=1e-6)
    assert np.all(e.diode_loss[2:] > 0)
