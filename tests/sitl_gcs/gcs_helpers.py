"""Helpers for the GCS-in-the-loop tests: the real emulator (a subprocess) over real UDP."""

from __future__ import annotations

import asyncio
import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from nsf_gcs.mavlink.modes import ModeIntent, intent_of_mode
from nsf_gcs.mission.fly import Backend
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.mission.model import Mission
from nsf_gcs.runtime.clock import ScaledClock
from nsf_gcs.runtime.vehicle import VehicleEndpoint, open_vehicles

MISSIONS = Path(__file__).resolve().parents[2] / "configs" / "missions"
SPEEDUP = 3.0  # fast enough for the suite; at 4x a 2-core VM's scheduling hiccups (7-13 ms)
# exceed a control period (8.3 ms wall) often enough to cost the tighter criteria
# The vehicle backends the in-the-loop tests run on ([runtime] backend / fly(backend=...)).
BACKENDS: tuple[Backend, ...] = ("mavlink", "mavsdk")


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


async def observe(urls: Sequence[tuple[str, int]], seconds: float) -> dict[int, dict[str, Any]]:
    """Listen to the vehicles at `urls` [(url, sysid)] for `seconds` real seconds (no commands)
    and report, per sysid, whether it was armed, its mode and its last position."""
    out: dict[int, dict[str, Any]] = {}
    endpoints = [VehicleEndpoint(url, sysid) for url, sysid in urls]
    async with open_vehicles(endpoints, clock=ScaledClock(SPEEDUP),
                             heartbeat_rate_hz=0.0) as proxies:  # fmt: skip
        await asyncio.sleep(seconds)
        for sysid, proxy in proxies.items():
            t = proxy.telemetry
            hb, flavour = t.heartbeat, t.flavour
            mode = None if hb is None or flavour is None else intent_of_mode(flavour,
                                                                            hb.custom_mode)
            out[sysid] = {"heartbeat": hb is not None, "armed": t.armed, "mode": mode,
                          "position": None if t.position is None else t.position.position_enu}
    return out


__all__ = ["BACKENDS", "MISSIONS", "SPEEDUP", "ModeIntent", "mission_text", "observe",
           "read_timeseries",
           "write_mission"]
