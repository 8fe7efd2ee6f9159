"""Simulated inter-robot radio: range-gated, acknowledged trajectory relay (thesis 3.2).

Plain Python core of ``ctramp_relay.relay_node``; no rclpy, no wall clock (every
call takes the time as an argument).
"""
from .config import RadioConfig, validate_config
from .link import ABANDONED, DELIVERED, IN_FLIGHT, PENDING, LinkStats, RadioLink, Transmission
from .network import RadioNetwork
from .range_gate import RangeGate
from .trajectory_store import StoreResult, TrajectoryStore, check_points
from .wire import heightmap_bytes, peer_update_bytes

__all__ = [
    "ABANDONED", "DELIVERED", "IN_FLIGHT", "PENDING", "LinkStats", "RadioConfig", "RadioLink",
    "RadioNetwork", "RangeGate", "StoreResult", "TrajectoryStore", "Transmission", "check_points",
    "heightmap_bytes", "peer_update_bytes", "validate_config",
]
