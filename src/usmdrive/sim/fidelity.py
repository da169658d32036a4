"""The two engines side by side: envelope and switch-exact, each with firmware and plant.

:func:`usmdrive.power.bench.fidelity_soft_start` compares the two power chains fed the
same registers. Here each fidelity runs the whole engine: its own feed-forward decides
the registers from its own readings, so what is compared is what a host sees through
either ``--fidelity``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from usmdrive.params import Params
from usmdrive.protocol import Interpreter
from usmdrive.sim.engine import Engine, Fidelity


def piezo_trace(params: Params, fidelity: Fidelity, setup: str, periods: int) -> np.ndarray:
    """Piezo voltage phasors (V), shape (periods, 4): a fresh engine of ``fidelity`` runs
    the protocol lines ``setup``, then ``periods`` control periods one at a time."""
    engine = Engine(params, fidelity=fidelity)
    host = Interpreter(engine.firmware)
    host.feed(setup.encode())
    step = f"SYST:STEP {engine.dt!r}\n".encode()
    rows = []
    for _ in range(periods):
        host.feed(step)
        rows.append(engine.piezo_voltages)
    return np.array(rows, complex)


def engine_soft_start(params: Params, mode: str = "DUAL", torque_nm: float = 0.0,
                      hold_s: float = 0.05) -> dict[str, Any]:
    """Both engines through a soft start from rest, compared control period by period.

    Parameters
    ----------
    params : Params
        The parameter set (its ramp time, voltage and frequency are the engine's
        defaults; the ramp is ``OUTP:RAMP``'s default).
    mode : str
        ``MODE`` of the run (channels it does not drive read 0 in both).
    torque_nm : float
        Brake torque, N·m.
    hold_s : float
        Time compared after the ramp's end, s.

    Returns
    -------
    dict
        ``ramp_pct_of_full_scale`` (largest ``|v_env - v_sw|`` over the four groups
        during the ramp, % of the amplitude set) and ``ramp_at_s`` where it occurs;
        ``after_pct_of_full_scale`` over ``hold_s`` after the ramp; ``ramp_s``.
    """
    probe = Engine(params)
    settings = probe.firmware.settings
    ramp_s, full = settings.ramp_s, 0.5 * settings.voltage_vpp
    periods = round((ramp_s + hold_s) / probe.dt)
    setup = f"MODE {mode}\nLOAD:TORQ {torque_nm!r}\nOUTP ON\n"
    env = piezo_trace(params, Fidelity.ENVELOPE, setup, periods)
    sw = piezo_trace(params, Fidelity.SWITCH, setup, periods)
    diff = np.abs(env - sw).max(axis=1) / full
    t = (np.arange(periods) + 1) * probe.dt
    ramp = t <= ramp_s + 1e-12
    k = int(np.argmax(np.where(ramp, diff, -1.0)))
    return {"mode": mode, "ramp_s": ramp_s,
            "ramp_pct_of_full_scale": float(100.0 * diff[ramp].max()),
            "ramp_at_s": float(t[k]),
            "after_pct_of_full_scale": float(100.0 * diff[~ramp].max())}
