"""The fault campaign's truth check (tools/truth_check.py): it finds the offset between the
ground station's clock and the emulator's stamps and which sysid is which robot, and the true
errors it gives are those of the true positions, whatever the ground station believed."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np
import pytest

from nsf_gcs.formation.kinematics import forward

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from truth_check import Q_NAMES, truth_check

OFFSET_S = 7.31  # emulator stamp minus GCS clock
PERIOD_S = 0.05  # the tap's fixes and the control ticks alike
SYSID_OF_ROBOT = {1: 3, 2: 1, 3: 2}  # robot k is this sysid
FORGED = 3.0  # m north on robot 1 from t = 5 s


def _true_positions(t: np.ndarray) -> np.ndarray:
    """(len(t), 3, 3): a triangle sliding east and turning slowly."""
    angle = 0.05 * t
    base = np.array([[2.0, 0.0, 2.0], [-1.0, 1.7, 2.0], [-1.0, -1.7, 2.0]])
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    out = np.empty((len(t), 3, 3))
    out[:, :, 0] = c * base[:, 0] - s * base[:, 1] + 0.3 * t[:, None]
    out[:, :, 1] = s * base[:, 0] + c * base[:, 1]
    out[:, :, 2] = base[:, 2]
    return out


def _write_flight(path: Path, forge: bool) -> dict[int, list[tuple[float, float, float, float]]]:
    stamps = np.arange(0.0, 40.0, PERIOD_S)
    truth_x = _true_positions(stamps)
    truth = {SYSID_OF_ROBOT[k + 1]: [(float(t), *map(float, truth_x[i, k]))
                                     for i, t in enumerate(stamps)] for k in range(3)}
    clock = stamps[stamps > OFFSET_S + 1.0][:500] - OFFSET_S
    # The GCS used the newest fix at its tick (a tick falls just after a fix).
    used = _true_positions(clock + OFFSET_S)
    t = clock - clock[0]
    believed = used.copy()
    if forge:
        believed[t >= 5.0, 0, 1] += FORGED
    names = ["t", *(f"{a}{k}" for k in (1, 2, 3) for a in "xyz"), *Q_NAMES,
             *(f"{n}_ref" for n in Q_NAMES), "t_clock"]
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(names)
        for i in range(len(clock)):
            # References: the truth itself, so the true errors are nil.
            writer.writerow([t[i], *believed[i].ravel(), *forward(believed[i]),
                             *forward(used[i]), clock[i] + 0.001])
    return truth


@pytest.mark.parametrize("forge", [False, True])
def test_truth_check_aligns_clocks_and_sees_through_a_forgery(tmp_path: Path,
                                                              forge: bool) -> None:
    timeseries = tmp_path / "timeseries.csv"
    truth = _write_flight(timeseries, forge)
    result = truth_check(timeseries, truth, transient_s=2.0)
    assert result["robots"] == {f"R{k}": s for k, s in SYSID_OF_ROBOT.items()}
    assert result["clock_offset_s"] == pytest.approx(OFFSET_S, abs=PERIOD_S)
    assert result["align_median_m"] < 1e-6
    assert max(result["true_rms"].values()) < 1e-6
    believed_off = result["believed_vs_true_max_m"]
    if forge:
        assert believed_off["R1"] == pytest.approx(FORGED, abs=1e-3)
        assert result["believed_rms"]["centroid"] > 0.5  # the forged robot moves the centroid
    else:
        assert max(believed_off.values()) < 1e-6
        assert max(result["believed_rms"].values()) < 1e-6
    assert believed_off["R2"] < 1e-6 and believed_off["R3"] < 1e-6


def test_truth_check_says_why_it_cannot_tell(tmp_path: Path) -> None:
    assert "error" in truth_check(tmp_path / "missing.csv", {}, 15.0)
    timeseries = tmp_path / "timeseries.csv"
    truth = _write_flight(timeseries, forge=False)
    del truth[SYSID_OF_ROBOT[1]]
    assert "error" in truth_check(timeseries, truth, 15.0)
