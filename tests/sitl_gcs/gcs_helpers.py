"""Helpers for the GCS-in-the-loop tests: the real emulator and the GCS exchanging MAVLink over
UDP, in lockstep (both on the test's virtual-time loop, see conftest.py) or, for the tests
marked `realtime`, with the emulator as its own process on the wall clock."""

from __future__ import annotations

import asyncio
import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nsf_gcs.mavlink.modes import ModeIntent, intent_of_mode
from nsf_gcs.mission.flight import build_flight
from nsf_gcs.mission.fly import fly
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.model import Mission
from nsf_gcs.mission.outcome import FlightOutcome
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.vehicle import VehicleEndpoint, open_vehicles

MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"
#: The emulator's speed-up in the `realtime` tests: fast enough for the suite; at 4x a 2-core
#: VM's scheduling hiccups (7-13 ms) exceed a control period (8.3 ms wall) too often.
REALTIME_SPEEDUP = 3.0


async def fly_lockstep(missions: Sequence[Mission], out_dir: Path, **options: Any) -> FlightOutcome:
    """The flight of `missions` on the built-in emulator in lockstep on the running
    (virtual-time) loop; no plots unless asked for."""
    options.setdefault("plots", False)
    return await fly(build_flight(missions), out_dir, sitl=True, lockstep=True, **options)


def mission_text(name: str, *replacements: tuple[str, str], append: str = "") -> str:
    """A mission file's text with exact replacements (each must match) and extra tables."""
    text = (MISSIONS / f"{name}.toml").read_text(encoding="utf-8")
    for old, new in replacements:
        assert old in text, f"{old!r} not in {name}"
        text = text.replace(old, new, 1)
    return text + append


def write_mission(tmp_path: Path, text: str, file: str = "mission.toml") -> Mission:
    path = tmp_path / file
    path.write_text(text, encoding="utf-8")
    return load_mission(path)


def read_timeseries(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    return rows[0], np.array(rows[1:], dtype=float)


async def observe(urls: Sequence[tuple[str, int]], seconds: float,
                  speedup: float = 1.0) -> dict[int, dict[str, Any]]:  # fmt: skip
    """Listen to the vehicles at `urls` [(url, sysid)] for `seconds` of the loop's time (no
    commands; `speedup`: the emulator's) and report, per sysid, whether it was armed, its mode
    and its last position."""
    out: dict[int, dict[str, Any]] = {}
    endpoints = [VehicleEndpoint(url, sysid) for url, sysid in urls]
    clock = ScaledClock(speedup, monotonic=asyncio.get_running_loop().time)
    async with open_vehicles(endpoints, clock=clock, heartbeat_rate_hz=0.0) as proxies:
        await asyncio.sleep(seconds)
        for sysid, proxy in proxies.items():
            t = proxy.telemetry
            hb, flavour = t.heartbeat, t.flavour
            mode = None if hb is None or flavour is None else intent_of_mode(flavour,
                                                                            hb.custom_mode)
            out[sysid] = {"heartbeat": hb is not None, "armed": t.armed, "mode": mode,
                          "position": None if t.position is None else t.position.position_enu}
    return out


__all__ = ["MISSIONS", "REALTIME_SPEEDUP", "ModeIntent", "fly_lockstep", "mission_text",
           "observe", "read_timeseries", "write_mission"]
