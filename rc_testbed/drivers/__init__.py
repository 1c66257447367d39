"""Scripted expert drivers: lane keeping, overtaking, leaders, recovery injection, DART, DAgger.

Every driver follows `base.Driver`: `reset(rng)` then `act(ego, others, time_s)` at
25 Hz, returning a `DriverOutput` (executed command, clean label, record gate,
mode, phase). Randomness comes only from the rng given to `reset`.
"""

from rc_testbed.drivers.base import MODES, Driver, DriverOutput
from rc_testbed.drivers.dagger import DaggerMix, dagger_labels
from rc_testbed.drivers.dart import DART
from rc_testbed.drivers.lane_keeper import LaneKeeper, LaneKeeperConfig
from rc_testbed.drivers.leader import Leader, Stationary
from rc_testbed.drivers.overtake import OvertakeConfig, OvertakeDriver
from rc_testbed.drivers.recovery import OscillatingRecovery, RecoveryConfig, recovery_gate
from rc_testbed.drivers.speed_profile import SpeedProfileConfig, target_speed

__all__ = [
    "MODES",
    "Driver",
    "DriverOutput",
    "LaneKeeper",
    "LaneKeeperConfig",
    "Leader",
    "Stationary",
    "OvertakeConfig",
    "OvertakeDriver",
    "OscillatingRecovery",
    "RecoveryConfig",
    "recovery_gate",
    "DART",
    "DaggerMix",
    "dagger_labels",
    "SpeedProfileConfig",
    "target_speed",
]
