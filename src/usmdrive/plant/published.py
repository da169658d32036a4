"""The published measurements the plant must reproduce (Dong & Xu 2023, restated).

Speeds in rpm at 300 Vpp and 150 N preload; stator alone at 47.5 kHz, rotor alone at
48.0 kHz, dual-driven (same direction) at 47.5 kHz for both vibrators.
"""

TORQUES = (0.0, 0.1, 0.2, 0.3, 0.4)  #: load torque, N·m
STATOR = (30.2, 29.5, 26.5, 24.8, 22.4)  #: rpm
ROTOR = (20.1, 16.5, 12.9, 10.7, 9.6)  #: rpm
DUAL = (48.1, 45.8, 42.5, 35.1, 32.1)  #: rpm
#: the paper's "stator + rotor" column: the sum of the single modes' speeds, rpm
SINGLES_SUM = (50.3, 46.0, 39.4, 35.5, 32.0)
STALL_TORQUE = {"stator": 0.65, "rotor": 0.5, "dual": 0.83}  #: N·m
BEST_FREQUENCY_HZ = {"stator": 47500.0, "rotor": 48000.0}
NO_LOAD_SPEED = {"stator": 30.2, "rotor": 20.1, "dual": 48.1}  #: rpm
