"""Lockstep simulation: one asyncio loop on virtual time with in-memory UDP.

The emulator (`sitl`) and the ground station (`nsf_gcs`) run in one process on a
`VirtualTimeLoop`; they still exchange real MAVLink frames, as datagrams of a `MemoryNetwork`.
Simulated time moves only when both have done everything due at the current instant, so a
flight gives the same result on any machine under any load, as fast as the CPU computes it.
This package imports neither of them.
"""

from lockstep.loop import REAL_POLL_INTERVAL_S, LockstepError, VirtualTimeLoop, run
from lockstep.network import MemoryDatagramTransport, MemoryNetwork, NetworkStats

__all__ = [
    "REAL_POLL_INTERVAL_S",
    "LockstepError",
    "MemoryDatagramTransport",
    "MemoryNetwork",
    "NetworkStats",
    "VirtualTimeLoop",
    "run",
]
