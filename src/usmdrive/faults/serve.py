"""``usmdrive serve --control PATH``: the control port and the faulty host line, wired up."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable

import numpy as np

from usmdrive.faults.control import ControlInterpreter
from usmdrive.faults.line import FaultyLine
from usmdrive.faults.ports import RunningEngine
from usmdrive.ranges import range_point
from usmdrive.transport import PtyPort, PtyServer
from usmdrive.transport.pty_server import Handler

#: second entropy word of the line faults' random stream (the sensors use the seed alone)
LINE_STREAM = 0x11E


class ControlPort:
    """A control pty at ``path`` (mode 0o600) and the host handler behind a faulty line.

    Parameters
    ----------
    path : str or Path
        Where the control port's link is made; refused if anything exists there.
    engine : RunningEngine
        The engine whose ``faults`` the port drives.
    host_handler : Handler
        The host port's interpreter.
    seed : int
        Seed of the line faults' random stream.
    log : callable, optional
        Told of each fault change (default: a line on stderr).

    Attributes
    ----------
    handler : FaultyLine
        What the host port must serve instead of ``host_handler``.
    server : PtyServer
        The control port's server, a companion of the host port's loop.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        engine: RunningEngine,
        host_handler: Handler,
        seed: int,
        log: Callable[[str], None] | None = None,
    ) -> None:
        def note(text: str) -> None:
            sys.stderr.write(f"usmdrive: fault {text} at t={engine.time():.6g} s\n")

        rng = np.random.default_rng([seed, LINE_STREAM])
        self.handler = FaultyLine(host_handler, engine.faults, engine.time, rng)
        def whole_periods() -> float:
            # the time as the host's SYST:TIME? gives it: whole periods, no float noise
            return range_point(0.0, engine.dt, engine.ticks)

        control = ControlInterpreter(engine.faults, whole_periods, on_change=log or note)
        port = PtyPort(link=path, mode=0o600)
        try:
            self.server = PtyServer(port, control)
        except BaseException:
            port.close()
            raise

    @property
    def companion(self) -> tuple[PtyServer, bool]:
        """The control server for ``serve_pty(companions=...)``, its path not announced."""
        return (self.server, False)

    def close(self) -> None:
        """Close the control port (its link is removed)."""
        self.server.close()
