"""Switch-exact chain's block kernel: the same periods as before it, and as its reference.

``switch_from_rest.npz`` holds what the chain gave before the block kernel (the periods
as cached matrix powers through ``np.einsum``) in :func:`drive_from_rest`: the piezo
phasors of every period over the first ``SHORT_S``, and every ``LONG_STRIDE``-th period's
with the end state over ``LONG_S``. It was written by running this module as a script
(``python -m tests.power.test_switch_kernel write FILE``) on that version of the chain,
on the parameter set of that time, ``switch_from_rest.toml`` beside it (the chain's
networks and the groups' motional branches come from it; the shipped set has been
refitted since): the tests run on that set.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from usmdrive import jit
from usmdrive.modes import Direction, Mode
from usmdrive.params import Params
from usmdrive.power.period_stack import advance_mapped_reference
from usmdrive.power.pwm import channel_settings
from usmdrive.power.switch_exact import SwitchChain
from usmdrive.power.switch_kernel import ANCHOR_G, N_MAP_ROWS, advance_mapped

FIXTURE = Path(__file__).with_name("switch_from_rest.npz")
#: the parameter set the fixture was recorded with
RECORDED_SET = Path(__file__).with_name("switch_from_rest.toml")
#: DUAL at 47.5 kHz, 300 Vpp: period counter, full widths, trims (counts), dead time
PERIOD_COUNTS = 2105
WIDTHS = (595, 595, 271, 271)
TRIMS = (-640.1, -639.3, -936.9, -937.2)
DEAD_COUNTS = 10
#: the widths ramp up over this, rewritten every RAMP_STEP periods, s
RAMP_S = 0.004
RAMP_STEP = 8
#: periods per call once held (the rate an engine updates the contact reaction at)
HOLD_STEP = 64
SHORT_S = 0.01
LONG_S = 0.2
LONG_STRIDE = 25
#: agreement asked of the piezo phasors, V
TOLERANCE_V = 1e-9


def drive_from_rest(params: Params, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Piezo phasors of every period (periods, 4) and the end state (4, 9) of a start.

    From rest with all bridges off: the widths ramp (arcsine, as a soft start) to
    ``WIDTHS`` over ``RAMP_S``, then hold, the contact voltage changed every
    ``HOLD_STEP`` periods (as a plant would) so that states jump between calls.
    """
    chain = SwitchChain(params)
    period_s = PERIOD_COUNTS * chain.tick_s
    ramp = round(RAMP_S / period_s)
    total = round(seconds / period_s)
    out = []
    done = 0
    while done < total:
        frac = min(1.0, (done + RAMP_STEP) / ramp)
        if done < ramp:
            n = PERIOD_COUNTS
            widths = [round(n / math.pi * math.asin(frac * math.sin(math.pi * w / n)))
                      for w in WIDTHS]
            regs = channel_settings(
                Mode.DUAL, Direction.FWD, widths, 30.0, PERIOD_COUNTS,
                dead_counts=DEAD_COUNTS, trim_counts=TRIMS,
            )
            chain.write(regs)
            step = RAMP_STEP
        else:
            t = done * period_s
            chain.set_contact_emf([2.0 * math.sin(40.0 * t + c) for c in range(4)])
            step = HOLD_STEP
        step = min(step, total - done)
        out.append(chain.advance(step).v_piezo)
        done += step
    return np.concatenate(out), chain.x.copy()


def recorded() -> Params:
    """The parameter set the fixture was recorded with."""
    from usmdrive import params

    return params.load(RECORDED_SET)


@pytest.fixture(scope="module")
def before() -> dict[str, np.ndarray]:
    with np.load(FIXTURE) as data:
        return dict(data)


@pytest.mark.parametrize("kernel", [True, False], ids=["kernel", "reference"])
@pytest.mark.parametrize(
    "window", ["short", pytest.param("long", marks=pytest.mark.slow)]
)
def test_start_from_rest_as_before_the_kernel(before, monkeypatch, kernel, window) -> None:
    if kernel and not jit.enabled():
        pytest.skip("kernels disabled (USMDRIVE_JIT=0)")
    monkeypatch.setattr(jit, "ENABLED", kernel)
    seconds, stride = (SHORT_S, 1) if window == "short" else (LONG_S, LONG_STRIDE)
    v_piezo, x = drive_from_rest(recorded(), seconds)
    want = before[f"{window}_v_piezo"]
    assert v_piezo[::stride].shape == want.shape
    assert np.abs(v_piezo).max() > 100.0  # the ramp reached the drive
    err = np.abs(v_piezo[::stride] - want).max()
    print(f"largest piezo phasor difference over {seconds} s: {err:.2e} V")
    assert err <= TOLERANCE_V
    if window == "long":
        np.testing.assert_allclose(x, before["long_x"], rtol=1e-9, atol=1e-9)


def _stack(rng: np.random.Generator, n_ch: int, n_rows: int) -> dict[str, np.ndarray]:
    """Random contracting maps with check rows that bind now and then along the run."""
    maps = np.zeros((n_ch, 9, N_MAP_ROWS))
    powers = np.zeros((n_ch, 33, 9, 9))
    checks = np.zeros((n_ch, 2 * n_rows, 9))
    for c in range(n_ch):
        # a rotation with decay in the network states, the constant held, accumulators
        # summing the primary current
        phi = np.eye(9)
        turn = rng.uniform(0.2, 0.6)
        phi[:2, :2] = 0.999 * np.array(
            [[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]]
        )
        phi[2:5, 2:5] = 0.98 * np.eye(3) + 0.01 * rng.standard_normal((3, 3))
        phi[:5, 5] = rng.standard_normal(5) * 0.01
        phi[7, :5] = rng.standard_normal(5) * 1e-6
        maps[c, :, :9] = phi.T
        maps[c, :, 9:] = rng.standard_normal((9, 6)) * 0.1
        powers[c, 0] = np.eye(9)
        for k in range(1, 33):
            powers[c, k] = phi @ powers[c, k - 1]
        checks[c, :n_rows, :5] = rng.standard_normal((n_rows, 5))
        checks[c, :n_rows, 5] = rng.uniform(0.3, 1.5, n_rows)  # mostly positive
        checks[c, n_rows:, :5] = 0.5 * rng.standard_normal((n_rows, 5))
    return {"maps": maps, "powers": powers, "checks": checks}


def _bounds(checks: np.ndarray, n_rows: int) -> np.ndarray:
    from usmdrive.power.period_stack import _row_bounds

    return np.stack(
        [
            np.concatenate([_row_bounds(ch[:n_rows]), _row_bounds(ch[n_rows:])])
            for ch in checks
        ]
    )


def test_kernel_stops_where_the_reference_does() -> None:
    """Over random stacks and states, the bounded sign check takes exactly the periods
    the full check takes, with the same phasors and states (the kernel run reusing its
    anchors from call to call)."""
    rng = np.random.default_rng(17)
    n_ch, n_rows, k_len = 4, 3, 32
    stops = set()
    for trial in range(40):
        s = _stack(rng, n_ch, n_rows)
        bounds = _bounds(s["checks"], n_rows)
        anchor = np.zeros((n_ch, 11))
        anchor[:, ANCHOR_G] = -math.inf
        check_cols = s["checks"].transpose(0, 2, 1).copy()
        phasor_cols = np.stack(
            [s["maps"][:, :, 9:12], s["maps"][:, :, 12:15]], axis=3
        ).reshape(n_ch, 9, 6)
        for _call in range(4):
            x = np.zeros((n_ch, 9))
            x[:, :5] = rng.standard_normal((n_ch, 5)) * rng.uniform(0.05, 0.6)
            x[:, 5] = 1.0
            starts, phasors_ref, taken_ref = advance_mapped_reference(
                s["powers"], phasor_cols, check_cols, x, k_len
            )
            phasors = np.zeros((k_len, n_ch, 3), complex)
            bus = np.zeros((k_len, n_ch))
            x_kernel = x.copy()
            taken = advance_mapped(
                s["maps"], s["checks"], np.full(n_ch, n_rows, np.int64), bounds, anchor,
                x_kernel, k_len, 0, 1e-5, phasors, bus,
            )
            assert taken == taken_ref, f"trial {trial}"
            np.testing.assert_allclose(phasors[:taken], phasors_ref, atol=1e-12)
            np.testing.assert_allclose(x_kernel, starts[:, taken], atol=1e-12)
            stops.add(taken)
    # the runs stopped early and ran through: both branches of the decision were seen
    assert 0 in stops and k_len in stops and len(stops) > 3


def test_kernel_warm_up_is_registered() -> None:
    assert "power.switch_kernel" in jit._WARMUPS
    jit._WARMUPS["power.switch_kernel"]()  # runs on its own small inputs


def _write(path: str) -> None:

    published = recorded()
    short, _ = drive_from_rest(published, SHORT_S)
    long, x = drive_from_rest(published, LONG_S)
    np.savez_compressed(
        path, short_v_piezo=short, long_v_piezo=long[::LONG_STRIDE], long_x=x
    )


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] != "write":
        raise SystemExit("usage: python -m tests.power.test_switch_kernel write FILE")
    _write(sys.argv[2])
