"""Safety supervisor: each check fires once per episode, at the right threshold, and only for
fresh data; bad limits are refused with a message."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nsf_gcs.runtime.supervisor import (
    Finding,
    FindingKind,
    SafetyLimits,
    SafetySupervisor,
    Severity,
)

SYSIDS = (1, 2, 3)


def _check(sup: SafetySupervisor, x: list[list[float]], *, v: list[list[float]] | None = None,
           age: list[float] | None = None, sp_age: list[float] | None = None,
           airborne: bool = True, aerial: tuple[bool, ...] = (True, True, True),
           max_speed: float = 3.0) -> list[Finding]:  # fmt: skip
    n = len(x)
    return sup.check(
        SYSIDS[:n], np.array(x, dtype=float),
        np.zeros((n, 3)) if v is None else np.array(v, dtype=float),
        np.zeros(n) if age is None else np.array(age, dtype=float),
        np.full(n, math.nan) if sp_age is None else np.array(sp_age, dtype=float),
        np.array(aerial), np.full(n, airborne), np.full(n, max_speed),
    )


FAR = [[0.0, 0.0, 2.0], [5.0, 0.0, 2.0], [0.0, 5.0, 2.0]]


def kinds(findings: list[Finding]) -> list[FindingKind]:
    return [f.kind for f in findings]


def test_nominal_snapshot_has_no_findings() -> None:
    sup = SafetySupervisor()
    assert _check(sup, FAR, sp_age=[0.03, 0.03, 0.03]) == []
    assert sup.min_separation_seen_m == pytest.approx(5.0)


def test_link_loss_reported_once_then_regained() -> None:
    sup = SafetySupervisor(SafetyLimits(telemetry_timeout_s=0.25))
    assert _check(sup, FAR, age=[0.0, 0.24, 0.0]) == []
    lost = _check(sup, FAR, age=[0.0, 0.26, 0.0])
    assert kinds(lost) == [FindingKind.LINK_LOST] and lost[0].sysids == (2,)
    assert lost[0].severity is Severity.HOLD and "0.26 s old" in lost[0].message
    assert _check(sup, FAR, age=[0.0, 5.0, 0.0]) == []  # same episode: silent
    assert sup.lost_sysids == {2}
    back = _check(sup, FAR, age=[0.0, 0.01, 0.0])
    assert kinds(back) == [FindingKind.LINK_REGAINED] and back[0].severity is Severity.INFO
    assert sup.lost_sysids == frozenset()
    never = _check(SafetySupervisor(), FAR, age=[math.inf, 0.0, 0.0])
    assert "never received" in never[0].message


def test_lost_vehicle_is_ignored_by_geometric_checks() -> None:
    sup = SafetySupervisor()
    x = [[0.0, 0.0, 2.0], [0.1, 0.0, 2.0], [500.0, 0.0, -9.0]]  # stale garbage for 2 and 3
    found = _check(sup, x, age=[0.0, 1.0, 1.0])
    assert kinds(found) == [FindingKind.LINK_LOST, FindingKind.LINK_LOST]


def test_geofence_and_altitude_abort() -> None:
    limits = SafetyLimits(geofence_min_m=(-10, -10, -1), geofence_max_m=(10, 10, 5))
    sup = SafetySupervisor(limits)
    out = [[0.0, 0.0, 2.0], [11.0, 0.0, 2.0], [0.0, 5.0, 2.0]]
    found = _check(sup, out)
    assert kinds(found) == [FindingKind.GEOFENCE] and found[0].sysids == (2,)
    assert found[0].severity is Severity.ABORT and "(11.00, 0.00, 2.00) m" in found[0].message
    assert _check(sup, out) == []
    low = [[0.0, 0.0, 0.4], [5.0, 0.0, 2.0], [0.0, 5.0, 2.0]]
    assert _check(SafetySupervisor(), low, airborne=False) == []  # take-off / landing
    assert _check(SafetySupervisor(), low, aerial=(False, True, True)) == []  # a rover
    sup = SafetySupervisor()
    found = _check(sup, low)  # under the floor, above the abort altitude: a warning
    assert kinds(found) == [FindingKind.ALTITUDE_WARNING] and "0.40 m" in found[0].message
    assert found[0].severity is Severity.WARNING and _check(sup, low) == []
    low[0][2] = 0.25
    found = _check(sup, low)
    assert kinds(found) == [FindingKind.MIN_ALTITUDE] and "0.25 m" in found[0].message
    assert found[0].severity is Severity.ABORT and "abort altitude 0.3 m" in found[0].message
    low[0][2] = 0.45  # back up into the band: the warning episode still runs
    assert _check(sup, low) == []
    low[0][2] = 0.2  # straight from above the floor to below the abort: both, in order
    found = _check(SafetySupervisor(), low)
    assert kinds(found) == [FindingKind.ALTITUDE_WARNING, FindingKind.MIN_ALTITUDE]
    with pytest.raises(ValueError, match="abort_altitude_m"):
        SafetyLimits(min_altitude_m=0.5, abort_altitude_m=0.6)


def test_separation_warns_then_aborts() -> None:
    sup = SafetySupervisor(SafetyLimits(min_separation_m=1.0, abort_separation_m=0.5))
    x = [[0.0, 0.0, 2.0], [0.9, 0.0, 2.0], [0.0, 5.0, 2.0]]
    found = _check(sup, x)
    assert kinds(found) == [FindingKind.SEPARATION_WARNING] and found[0].sysids == (1, 2)
    assert found[0].severity is Severity.WARNING
    assert _check(sup, x) == []
    x[1][0] = 0.4
    found = _check(sup, x)
    assert kinds(found) == [FindingKind.SEPARATION_ABORT]
    assert "0.40 m apart" in found[0].message
    assert sup.min_separation_seen_m == pytest.approx(0.4)
    assert _check(sup, FAR) == []  # apart again: the episode ends
    x[1][0] = 0.9
    assert kinds(_check(sup, x)) == [FindingKind.SEPARATION_WARNING]


def test_overspeed_and_stale_setpoints() -> None:
    sup = SafetySupervisor(SafetyLimits(speed_margin=1.5, setpoint_max_age_s=0.5))
    v = [[4.4, 0.0, 0.0], [0.0, 4.6, 0.0], [0.0, 0.0, 9.0]]  # vertical speed is not limited here
    found = _check(sup, FAR, v=v, max_speed=3.0)
    assert kinds(found) == [FindingKind.OVERSPEED] and found[0].sysids == (2,)
    found = _check(sup, FAR, sp_age=[0.1, math.nan, 0.6])
    assert kinds(found) == [FindingKind.SETPOINT_STALE] and found[0].sysids == (3,)
    assert found[0].severity is Severity.HOLD


def test_shapes_and_limits_are_validated() -> None:
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        SafetySupervisor().check(SYSIDS, np.zeros((2, 3)), np.zeros((3, 3)), np.zeros(3),
                                 np.zeros(3), np.ones(3, bool), np.ones(3, bool), np.ones(3))
    with pytest.raises(ValueError, match="abort_separation_m"):
        SafetyLimits(min_separation_m=0.5, abort_separation_m=1.0)
    with pytest.raises(ValueError, match="geofence_min_m"):
        SafetyLimits(geofence_min_m=(0, 0, 0), geofence_max_m=(1, 1, 0))
    with pytest.raises(ValueError, match="telemetry_timeout_s"):
        SafetyLimits(telemetry_timeout_s=0.0)


def _pairs_one_by_one(p: list[list[float]], rows: list[int], limit: float
                     ) -> tuple[float, list[tuple[int, int, float]]]:  # fmt: skip
    """The closest pair and the close pairs, pair by pair (the supervisor's definition)."""
    closest, has_nan, close = math.inf, False, []
    for k, a in enumerate(rows):
        for b in rows[k + 1:]:
            dx, dy, dz = (p[a][c] - p[b][c] for c in range(3))
            d = math.sqrt((dx * dx + dz * dz) + dy * dy)
            if d < closest:
                closest = d
            elif d != d:
                has_nan = True
            if d < limit:
                close.append((a, b, d))
    return (math.nan if has_nan else closest), close


def test_closest_pairs_are_the_pairs_one_by_one() -> None:
    """The same closest distance (to the bit, NaN included) and the same close pairs in the
    same order as a pair-by-pair loop, for few and many vehicles, some of them not fresh."""
    from nsf_gcs.runtime.supervisor import _closest_pairs

    rng = np.random.default_rng(5)
    for trial in range(600):
        n = int(rng.integers(2, 40))
        x = rng.uniform(-6.0, 6.0, (n, 3)) * (1.0 if trial % 3 else 8.0)  # dense or spread
        if trial % 5 == 0:
            x[:, 0] = np.round(x[:, 0])  # many equal x
        if trial % 10 == 0:
            x[rng.integers(n), rng.integers(3)] = math.nan
        if trial % 7 == 0:
            x[1] = x[0]  # coincident
        rows = list(range(n)) if trial % 2 else sorted(
            int(r) for r in rng.choice(n, size=int(rng.integers(2, n + 1)), replace=False))
        p = x.tolist()
        limit = (1.5, 0.0, 4.0)[trial % 3]
        closest, close = _closest_pairs(p, rows, limit)
        expected_closest, expected_close = _pairs_one_by_one(p, rows, limit)
        assert repr(closest) == repr(expected_closest)
        assert close == expected_close


def test_separation_of_many_vehicles_is_reported_once_per_pair() -> None:
    sup = SafetySupervisor()
    n = 12
    x = np.array([[3.0 * k, 0.0, 2.0] for k in range(n)])
    x[7] = x[3] + [0.4, 0.0, 0.0]  # vehicles 4 and 8: below the abort separation
    x[10] = x[5] + [0.0, 0.8, 0.0]  # vehicles 6 and 11: below the minimum
    sysids = tuple(range(1, n + 1))
    args = (np.zeros((n, 3)), [True] * n, [True] * n, [True] * n, [3.0] * n)
    first = sup.check_state(sysids, x, *args)
    assert [(f.kind, f.sysids) for f in first] == [
        (FindingKind.SEPARATION_ABORT, (4, 8)), (FindingKind.SEPARATION_WARNING, (6, 11))]
    assert sup.check_state(sysids, x, *args) == []
    assert sup.min_separation_seen_m == pytest.approx(0.4)
