"""What the FPGA logic does: register file, sequencer, protection, sensor polling."""

from usmdrive.firmware_model.errors import DeviceError
from usmdrive.firmware_model.firmware import BridgeRequest, EnginePort, Firmware
from usmdrive.firmware_model.readings import BenchReadings, ChainReadings
from usmdrive.firmware_model.sensors import PollEvents, SensorPoller
from usmdrive.firmware_model.sequencer import Sequencer
from usmdrive.firmware_model.settings import RESET, DriveSettings

__all__ = [
    "RESET",
    "BenchReadings",
    "BridgeRequest",
    "ChainReadings",
    "DeviceError",
    "DriveSettings",
    "EnginePort",
    "Firmware",
    "PollEvents",
    "SensorPoller",
    "Sequencer",
]
