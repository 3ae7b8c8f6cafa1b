"""A lockstep flight is reproducible: the same mission and seed give byte-identical
timeseries.csv and summary.json (its "wall" section aside) in fresh processes with different
hash seeds, and with a CPU hog running beside them; another seed gives another flight (so the
comparison is not of constants). Seeded link faults (loss, latency, jitter) are on, so the
emulator's random streams are part of what must repeat."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.timeout(240), pytest.mark.realtime]  # processes of their own
MISSION = Path(__file__).resolve().parents[2] / "configs" / "missions" / "table1_3uav.toml"

FLIGHT = """
import sys
from pathlib import Path

import lockstep
from nsf_gcs.mission.flight import load_flight
from nsf_gcs.mission.fly import fly

link = {"loss_rate": 0.05, "latency_s": 0.02, "jitter_s": 0.01}
faults = {j: {"uplink": link, "downlink": link} for j in range(3)}
outcome = lockstep.run(fly(load_flight([sys.argv[1]]), Path(sys.argv[2]), sitl=True,
                           lockstep=True, seed=int(sys.argv[3]), faults=faults, plots=False))
sys.exit(int(outcome.code))
"""


def _fly(out: Path, seed: int, hash_seed: int) -> tuple[bytes, dict[str, object]]:
    env = {**os.environ, "PYTHONHASHSEED": str(hash_seed)}
    done = subprocess.run([sys.executable, "-c", FLIGHT, str(MISSION), str(out), str(seed)],
                          env=env, capture_output=True, text=True, timeout=180, check=False)
    assert done.returncode in (0, 1), done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary.pop("wall")["flight_s"] > 0.0  # the one wall-clock section
    return (out / "timeseries.csv").read_bytes(), summary


def test_same_seed_same_flight_on_any_run_and_load(tmp_path: Path) -> None:
    first_csv, first = _fly(tmp_path / "a", seed=7, hash_seed=1)
    second_csv, second = _fly(tmp_path / "b", seed=7, hash_seed=2)
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        loaded_csv, loaded = _fly(tmp_path / "c", seed=7, hash_seed=3)
    finally:
        hog.kill()
        hog.wait()
    assert len(first_csv) > 100_000
    assert first_csv == second_csv == loaded_csv
    assert first == second == loaded
    assert first["links"]["1"]["lost"] > 0  # the seeded loss did happen
    other_csv, _ = _fly(tmp_path / "d", seed=8, hash_seed=1)
    assert other_csv != first_csv
