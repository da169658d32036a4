"""What the FPGA logic does: register file, sequencer, PWM modulator, protection,
sensor polling."""

from usmdrive.firmware_model.amplitude_loop import AmplitudeLoop
from usmdrive.firmware_model.errors import DeviceError
from usmdrive.firmware_model.firmware import EnginePort, Firmware
from usmdrive.firmware_model.modulator import Modulator, RegisterChange
from usmdrive.firmware_model.readings import BenchReadings, ChainReadings
from usmdrive.firmware_model.request import BridgeRequest
from usmdrive.firmware_model.sensors import PollEvents, SensorPoller
from usmdrive.firmware_model.sequencer import Sequencer
from usmdrive.firmware_model.settings import RESET, DriveSettings

__all__ = [
    "RESET",
    "AmplitudeLoop",
    "BenchReadings",
    "BridgeRequest",
    "ChainReadings",
    "DeviceError",
    "DriveSettings",
    "EnginePort",
    "Firmware",
    "Modulator",
    "PollEvents",
    "RegisterChange",
    "SensorPoller",
    "Sequencer",
]
