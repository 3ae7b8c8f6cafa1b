"""Where the wall time of a lockstep flight goes: the main parts of both sides, per call.

The flight of `bench_lockstep.py` (Table 1, or N formations of it), with five methods wrapped in
a timer: the emulator's physics step of one vehicle (`Autopilot.step`), its telemetry after a
step (`VehicleEndpoint.on_step`), its receive path (`VehicleEndpoint._on_datagram`), the GCS's
receive path (`MavlinkLink._on_datagram`) and its control tick (`ControlLoop.tick`, every
formation). "rest" is everything else: the event loop, the in-memory network, the GCS's tasks
waking up, set-up and landing. The wrappers cost ~0.3 us a call, so the flight is slower than
in `bench_lockstep.py`; compare parts, and compare runs of two checkouts alternated, not with
that benchmark's figures. Prints the last of `--runs` flights (the first warms the caches).

    .venv/bin/python benchmarks/bench_lockstep_parts.py [--vehicles 3|12|30] [--runs 2]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import bench_lockstep

import lockstep
from nsf_gcs.mission.flight import build_flight
from nsf_gcs.mission.fly import fly
from nsf_gcs.mission.loader import load_mission
from nsf_gcs.runtime.control_loop import ControlLoop
from nsf_gcs.runtime.link import MavlinkLink
from sitl.autopilot.vehicle import Autopilot
from sitl.mavlink.endpoint import VehicleEndpoint

PARTS: tuple[tuple[type, str, str], ...] = (
    (Autopilot, "step", "emulator physics, one vehicle"),
    (VehicleEndpoint, "on_step", "emulator telemetry after a step"),
    (VehicleEndpoint, "_on_datagram", "emulator receive, a datagram"),
    (MavlinkLink, "_on_datagram", "GCS receive, a datagram"),
    (ControlLoop, "tick", "GCS control tick, all formations"),
)


class PartTimer:
    """Wall seconds and calls of each wrapped method."""

    def __init__(self) -> None:
        self.seconds: Counter[str] = Counter()
        self.calls: Counter[str] = Counter()

    def wrap(self, cls: type, name: str, label: str) -> None:
        inner: Callable[..., Any] = getattr(cls, name)
        seconds, calls, clock = self.seconds, self.calls, time.perf_counter

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                seconds[label] += clock() - start
                calls[label] += 1

        setattr(cls, name, timed)

    def clear(self) -> None:
        self.seconds.clear()
        self.calls.clear()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicles", type=int, choices=(3, 12, 30), default=3)
    parser.add_argument("--runs", type=int, default=2)
    args = parser.parse_args(argv)
    timer = PartTimer()
    for cls, name, label in PARTS:
        timer.wrap(cls, name, label)
    with tempfile.TemporaryDirectory() as tmp:
        if args.vehicles == 3:
            mission = load_mission(bench_lockstep.TABLE1)
        else:
            path = bench_lockstep.formations_file(args.vehicles // 3, Path(tmp) / "x.toml")
            mission = load_mission(path)
        for run in range(args.runs):
            timer.clear()
            start_wall, start_cpu = time.perf_counter(), time.process_time()
            outcome = lockstep.run(fly(build_flight([mission]), Path(tmp) / f"run{run}",
                                       sitl=True, lockstep=True, plots=False,
                                       say=lambda _text: None))  # fmt: skip
            wall, cpu = time.perf_counter() - start_wall, time.process_time() - start_cpu
            if int(outcome.code) != 0:
                print(f"no figure: the flight failed: {outcome.reason}")
                return 1
    print(f"{args.vehicles} vehicles, one whole lockstep flight: {wall:.3f} s wall, "
          f"{cpu:.3f} s CPU")
    accounted = 0.0
    for label, seconds in timer.seconds.most_common():
        accounted += seconds
        calls = timer.calls[label]
        print(f"  {label:34} {seconds:7.3f} s {100 * seconds / wall:5.1f} %  {calls:7d} calls "
              f"{1e6 * seconds / calls:7.1f} us each")
    print(f"  {'rest':34} {wall - accounted:7.3f} s {100 * (wall - accounted) / wall:5.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
