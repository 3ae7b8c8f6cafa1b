"""The formation's errors from the vehicles' true positions, against what the ground station
believed: forged telemetry that reached the controller shows here, not in summary.json (whose
errors are computed from the positions the ground station was given).

The flight's timeseries.csv has one row per control tick: the positions the ground station
used, its formation variables and their references, on its flight clock `t_clock`. The
vehicles' true positions are every LOCAL_POSITION_NED the tap saw from them, on the
emulator's time stamps. The two time bases differ by a constant: in real time at 1x the
ground station's clock is its own loop's time, started when it started, not the emulator's
(it follows the stamps only with --sitl or a speed-up). That offset is estimated from the
data: the one at which the believed positions, under the best assignment of sysids to
robots R1..R3, are closest to the true ones, by the median over all robot-ticks (a median, so
that one robot fed forged positions for the whole flight, a third of the robot-ticks, does
not pull it). With an honest link the believed position is a true fix the ground station had
received, and the median distance at that offset is ~0 (it is reported: `align_median_m`).

The true position of robot k at a row is then the newest true fix with a stamp at or before
`t_clock + offset`; the true formation variables are the kinematics' `forward` of those
positions, and the errors are taken against the row's references as summary.json takes
them: over the tracking phase (t >= transient_s), angle errors wrapped, each group's RMS its
worst variable's.
"""

from __future__ import annotations

import csv
import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["GROUPS", "align", "truth_check"]

Q_NAMES = ("xF", "yF", "zF", "pF", "qF", "betaF", "phiF", "thetaF", "psiF")
GROUPS = {"centroid": (0, 1, 2), "shape": (3, 4), "angles": (5, 6, 7, 8)}
_ANGLES = slice(5, 9)
#: (t s, east, north, up): a vehicle's true positions as the tap saw them, in stamp order.
TruthHistory = Sequence[tuple[float, float, float, float]]
#: Offsets searched (s, emulator stamp minus GCS clock): the emulator starts first, the
#: ground station's clock starts at zero when it does, seconds later on a loaded machine.
OFFSET_RANGE_S = (-30.0, 120.0)
_STEPS_S = (0.25, 0.01, 0.0005)  # coarse to fine: each searched +-2 steps of the last


def _group_rms(err: np.ndarray) -> dict[str, float]:
    rms = np.sqrt(np.mean(err**2, axis=0))
    return {group: float(max(rms[list(rows)])) for group, rows in GROUPS.items()}


class _Track:
    """One vehicle's true positions, looked up by time (the newest at or before; NaN where
    there is none yet)."""

    def __init__(self, history: TruthHistory) -> None:
        data = np.asarray(history, dtype=float).reshape(-1, 4)
        self.stamps = data[:, 0]
        self.points = np.vstack([np.full((1, 3), np.nan), data[:, 1:]])

    def at(self, times: np.ndarray) -> np.ndarray:
        return self.points[np.searchsorted(self.stamps, times + 1e-6, side="right")]


def _score(believed: np.ndarray, clock: np.ndarray, tracks: Sequence[_Track],
           offset: float) -> tuple[float, tuple[int, ...]]:  # fmt: skip
    """(median believed-vs-true distance over robot-ticks, assignment) at `offset`, for the
    assignment of tracks to robots that makes it smallest."""
    truth = [track.at(clock + offset) for track in tracks]
    best: tuple[float, tuple[int, ...]] = (np.inf, ())
    for perm in itertools.permutations(range(len(tracks)), 3):
        d = np.concatenate([np.linalg.norm(believed[:, 3 * k:3 * k + 3] - truth[j], axis=1)
                            for k, j in enumerate(perm)])  # fmt: skip
        d = d[np.isfinite(d)]
        if len(d) > len(believed):  # more than a third of the robot-ticks have a truth
            score = float(np.median(d))
            if score < best[0]:
                best = (score, perm)
    return best


def align(believed: np.ndarray, clock: np.ndarray,
          tracks: Sequence[_Track]) -> tuple[float, float, tuple[int, ...]]:  # fmt: skip
    """(offset s, median distance m, assignment) making believed and true positions agree
    (see the module docstring); believed is (ticks, 9), clock (ticks,)."""
    lo, hi = OFFSET_RANGE_S
    best: tuple[float, float, tuple[int, ...]] = (np.inf, np.inf, ())
    for step in _STEPS_S:
        for offset in np.arange(lo, hi + step / 2, step):
            score, perm = _score(believed, clock, tracks, float(offset))
            if score < best[1]:
                best = (float(offset), score, perm)
        if not np.isfinite(best[0]):
            break
        lo, hi = best[0] - 2 * step, best[0] + 2 * step
    return best


def truth_check(timeseries: Path, truth: Mapping[int, TruthHistory],
                transient_s: float) -> dict[str, Any]:  # fmt: skip
    """Believed and true errors of a flight (see the module docstring); {"error": why} when
    it cannot be told."""
    from nsf_gcs.formation.kinematics import forward, wrap_angle

    if not timeseries.is_file():
        return {"error": f"no {timeseries.name}"}
    with timeseries.open(encoding="utf-8") as handle:
        all_rows = list(csv.DictReader(handle))
    sysids = sorted(s for s, history in truth.items() if history)
    if not all_rows or len(sysids) < 3:
        return {"error": "no rows or no truth for three vehicles"}
    tracks = [_Track(truth[s]) for s in sysids]

    def positions(rows: list[dict[str, str]]) -> np.ndarray:
        return np.array([[float(r[f"{a}{k}"]) for k in (1, 2, 3) for a in "xyz"] for r in rows])

    # Aligned on every row (the form-up too, before any forgery of the tracking starts).
    offset, residual, perm = align(positions(all_rows),
                                   np.array([float(r["t_clock"]) for r in all_rows]), tracks)
    if not perm:
        return {"error": "the true and believed positions never overlap in time"}
    rows = [r for r in all_rows if float(r["t"]) >= transient_s - 1e-9]
    if not rows:
        return {"error": "no tracking rows"}
    believed = positions(rows)
    q = np.array([[float(r[n]) for n in Q_NAMES] for r in rows])
    ref = np.array([[float(r[f"{n}_ref"]) for n in Q_NAMES] for r in rows])
    clock = np.array([float(r["t_clock"]) for r in rows])
    true_x = np.hstack([tracks[j].at(clock + offset) for j in perm])
    known = ~np.isnan(true_x).any(axis=1)
    if not known.any():
        return {"error": "no tick with all three true positions"}
    true_q = np.array([forward(x.reshape(3, 3)) for x in true_x[known]])
    err_true = true_q - ref[known]
    err_believed = q - ref
    for err in (err_true, err_believed):
        err[:, _ANGLES] = wrap_angle(err[:, _ANGLES])
    off = np.linalg.norm((believed - true_x)[known].reshape(-1, 3, 3), axis=2)  # (ticks, 3)
    return {
        "ticks": len(rows), "ticks_with_truth": int(known.sum()),
        "robots": {f"R{k + 1}": sysids[j] for k, j in enumerate(perm)},
        "clock_offset_s": round(offset, 4), "align_median_m": round(residual, 4),
        "believed_rms": _group_rms(err_believed), "true_rms": _group_rms(err_true),
        "believed_vs_true_max_m": {f"R{k + 1}": round(float(off[:, k].max()), 3)
                                   for k in range(3)},
        "ticks_believed_over_1m_off": {f"R{k + 1}": int((off[:, k] > 1.0).sum())
                                       for k in range(3)},
    }  # fmt: skip
