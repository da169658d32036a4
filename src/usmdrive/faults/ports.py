"""What the fault model needs of the engine it acts on, as narrow interfaces.

The engine hands itself to :class:`~usmdrive.faults.injector.FaultInjector` as
:class:`FaultedHardware`; the reaction-time figures and the control port drive it as a
:class:`RunningEngine`. So ``usmdrive.faults`` never imports the engine: ``usmdrive.sim``
sits above it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Protocol

from usmdrive.params import Params
from usmdrive.power.i2c import I2cBus
from usmdrive.power.ina226 import Ina226

if TYPE_CHECKING:
    from usmdrive.faults.injector import FaultInjector


class FaultedHardware(Protocol):
    """The hardware models a fault changes, and the engine's hooks to follow a change."""

    @property
    def params(self) -> Params:
        """The parameter set the hardware was built from."""
        ...

    @property
    def sensors(self) -> Sequence[Ina226]:
        """The stator's and the rotor's current sensors."""
        ...

    @property
    def i2c(self) -> I2cBus:
        """The bus the sensors are polled on."""
        ...

    @property
    def switch_exact(self) -> bool:
        """The power chain is the switch-exact one (it has no open lead to model)."""
        ...

    def time(self) -> float:
        """Simulated time, s."""
        ...

    def retune(self) -> None:
        """Re-derive the vibrators (temperature, resonance faults)."""
        ...

    def hardware_changed(self) -> None:
        """Solve the chain and the feed-forward afresh on the next tick."""
        ...


class ErrorSource(Protocol):
    """The firmware's device errors, as the reaction figures watch them."""

    def pending_errors(self) -> tuple[int, ...]:
        """Codes raised and not yet collected, oldest first."""
        ...


class RunningEngine(Protocol):
    """An engine that runs in virtual time with a fault injector."""

    @property
    def faults(self) -> FaultInjector:
        """The engine's active faults."""
        ...

    @property
    def firmware(self) -> ErrorSource:
        """The firmware whose errors tell a fault was noticed."""
        ...

    @property
    def dt(self) -> float:
        """Control period, s."""
        ...

    @property
    def ticks(self) -> int:
        """Control periods run since start (simulated time is ``ticks * dt``)."""
        ...

    def time(self) -> float:
        """Simulated time, s."""
        ...

    def step(self, seconds: float) -> None:
        """Advance virtual time."""
        ...
