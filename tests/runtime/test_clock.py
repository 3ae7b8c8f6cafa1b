"""ScaledClock: sim_time = t0 + K * (monotonic - m0), and sleeps in the same time base."""

import pytest

from nsf_gcs.runtime.clock import Clock, ScaledClock


def test_scaling_with_an_injected_monotonic_source() -> None:
    now = [100.0]
    clock = ScaledClock(speedup=4.0, t0=10.0, monotonic=lambda: now[0])
    assert isinstance(clock, Clock)
    assert clock.now() == 10.0
    now[0] = 100.5
    assert clock.now() == pytest.approx(12.0)
    assert clock.real_duration(2.0) == pytest.approx(0.5)
    assert clock.real_duration(-1.0) == 0.0


async def test_sleep_until_reaches_the_deadline_in_clock_time() -> None:
    clock = ScaledClock(speedup=20.0)
    deadline = clock.now() + 2.0  # 0.1 s real
    await clock.sleep_until(deadline)
    assert clock.now() >= deadline
    await clock.sleep_until(deadline - 5.0)  # in the past: returns at once


@pytest.mark.parametrize("speedup", [0.0, -1.0, float("nan"), 1e6])
def test_bad_speedup_is_refused(speedup: float) -> None:
    with pytest.raises(ValueError, match=r"speedup must be in \[0.01, 1000\]"):
        ScaledClock(speedup=speedup)
