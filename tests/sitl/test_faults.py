"""Fault decisions: seeded reproducibility, rates within tolerance, outage windows, spec checks."""

from __future__ import annotations

import pytest

from sitl.faults import FaultSpecError, LinkFaults, LinkFaultSpec, VehicleFaultSpec, derive_seed


def test_clean_link_delivers_everything_immediately() -> None:
    link = LinkFaults(LinkFaultSpec(), seed=1)
    assert all(link.plan(t * 0.01) == (0.0,) for t in range(1000))
    assert link.counters.offered == 1000 and link.counters.lost == 0


def test_same_seed_same_decisions_different_seed_different() -> None:
    spec = LinkFaultSpec(loss_rate=0.3, jitter_s=0.02, duplicate_rate=0.1, reorder_rate=0.1)
    run1 = LinkFaults(spec, seed=7)
    run2 = LinkFaults(spec, seed=7)
    run3 = LinkFaults(spec, seed=8)
    p1 = [run1.plan(i * 0.01) for i in range(500)]
    p2 = [run2.plan(i * 0.01) for i in range(500)]
    p3 = [run3.plan(i * 0.01) for i in range(500)]
    assert p1 == p2
    assert p1 != p3


@pytest.mark.parametrize("rate", [0.05, 0.2, 0.5])
def test_loss_rate_within_tolerance(rate: float) -> None:
    link = LinkFaults(LinkFaultSpec(loss_rate=rate), seed=3)
    n = 20_000
    lost = sum(1 for i in range(n) if link.plan(i * 0.001) == ())
    assert abs(lost / n - rate) < 0.02
    assert link.counters.lost == lost


def test_latency_and_jitter_bounds() -> None:
    link = LinkFaults(LinkFaultSpec(latency_s=0.05, jitter_s=0.01), seed=4)
    delays = [d for i in range(2000) for d in link.plan(float(i))]
    assert len(delays) == 2000
    assert min(delays) >= 0.05 and max(delays) <= 0.06
    assert max(delays) - min(delays) > 0.008  # jitter actually spreads them


def test_duplication_and_reordering_counted() -> None:
    link = LinkFaults(LinkFaultSpec(duplicate_rate=0.25, reorder_rate=0.25,
                                    reorder_delay_s=0.1), seed=5)
    plans = [link.plan(float(i)) for i in range(4000)]
    doubles = sum(1 for p in plans if len(p) == 2)
    late = sum(1 for p in plans for d in p if d >= 0.1)
    assert abs(doubles / 4000 - 0.25) < 0.03
    assert link.counters.duplicated == doubles
    assert link.counters.reordered == late > 0


def test_outage_window_drops_everything_inside_only() -> None:
    link = LinkFaults(LinkFaultSpec(outages_s=((2.0, 3.0), (5.0, 5.5))), seed=6)
    times = [i * 0.01 for i in range(700)]
    delivered = {t: link.plan(t) != () for t in times}
    assert all(not ok for t, ok in delivered.items() if 2.0 <= t < 3.0 or 5.0 <= t < 5.5)
    assert all(ok for t, ok in delivered.items() if not (2.0 <= t < 3.0 or 5.0 <= t < 5.5))
    assert link.counters.outage_dropped == 150


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"loss_rate": 1.5}, "loss_rate"),
        ({"duplicate_rate": -0.1}, "duplicate_rate"),
        ({"latency_s": float("nan")}, "latency_s"),
        ({"outages_s": ((3.0, 2.0),)}, "outage"),
    ],
)
def test_bad_specs_raise_with_the_field_name(kwargs: dict[str, object], fragment: str) -> None:
    with pytest.raises(FaultSpecError, match=fragment):
        LinkFaultSpec(**kwargs)  # type: ignore[arg-type]


def test_death_time_must_be_non_negative() -> None:
    with pytest.raises(FaultSpecError, match="death_time_s"):
        VehicleFaultSpec(death_time_s=-1.0)


def test_derived_seeds_are_stable_and_distinct() -> None:
    assert derive_seed(1, 0, "faults") == derive_seed(1, 0, "faults")
    seeds = {derive_seed(1, i, s) for i in range(3) for s in ("faults", "vehicle")}
    assert len(seeds) == 6
