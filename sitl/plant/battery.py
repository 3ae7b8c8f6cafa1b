"""Battery model: charge drained at a constant current that depends on whether the motors run,
and a terminal voltage from a typical discharge curve. Pure arithmetic on floats, no I/O."""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass

# Open-circuit voltage shape of a typical discharge, as (state of charge, fraction of the way
# from the empty to the full voltage). Flat in the middle, steep near empty: that is what makes
# a low-battery warning arrive late if one looks at voltage only.
_CURVE: tuple[tuple[float, float], ...] = (
    (0.0, 0.0),
    (0.05, 0.35),
    (0.1, 0.5),
    (0.3, 0.62),
    (0.6, 0.75),
    (0.9, 0.92),
    (1.0, 1.0),
)


@dataclass(frozen=True)
class BatteryParams:
    """capacity in mAh, voltages in V, currents in A, initial_fraction in [0, 1]."""

    capacity_mah: float
    voltage_full_v: float
    voltage_empty_v: float
    current_active_a: float
    current_idle_a: float
    initial_fraction: float = 1.0

    def __post_init__(self) -> None:
        for name in ("capacity_mah", "voltage_full_v", "voltage_empty_v"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"battery {name} must be a positive number, got {value!r}")
        for name in ("current_active_a", "current_idle_a"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"battery {name} must be >= 0, got {value!r}")
        if not 0.0 <= self.initial_fraction <= 1.0:
            raise ValueError(
                f"battery initial_fraction must be in [0, 1], got {self.initial_fraction!r}"
            )
        if self.voltage_empty_v >= self.voltage_full_v:
            raise ValueError("battery voltage_empty_v must be below voltage_full_v")


_CURVE_FRACTIONS = tuple(f for f, _ in _CURVE)


def _curve(fraction: float) -> float:
    """Piecewise-linear interpolation of _CURVE at a state of charge in [0, 1]."""
    if not fraction <= 1.0:  # beyond the last point (or NaN): no segment ends at or above it
        return 1.0
    # The first segment that ends at or above the fraction; a bisection rather than a walk
    # from empty, because a nearly full battery (the common case) is at the far end and the
    # voltage goes into every telemetry snapshot.
    i = bisect_left(_CURVE_FRACTIONS, fraction, 1)
    prev_f, prev_v = _CURVE[i - 1]
    f, v = _CURVE[i]
    return prev_v + (v - prev_v) * (fraction - prev_f) / (f - prev_f)


class Battery:
    """State of charge of one vehicle's battery.

    ``step(dt, motors_on)`` drains ``current * dt``; with motors on the (larger) active current.
    The charge never goes below 0; at 0 the voltage is the empty voltage.

    ``fraction`` (remaining charge as a fraction of capacity, in [0, 1]) and ``current_a``
    (current drawn during the last step, A) are attributes that step and set_fraction keep
    current, not properties: the autopilot reads them every step, and a property call costs
    several times an attribute. Read them; change the charge with set_fraction.
    """

    __slots__ = ("_active_a", "_capacity_mah", "_charge_mah", "_idle_a", "current_a",
                 "fraction", "params")

    def __init__(self, params: BatteryParams) -> None:
        self.params = params
        self._capacity_mah = params.capacity_mah
        # The (frozen) params' currents as slots: step runs every physics step.
        self._active_a = params.current_active_a
        self._idle_a = params.current_idle_a
        self.current_a = params.current_idle_a
        self._charge_mah = self.fraction = 0.0
        self._set_charge(params.capacity_mah * params.initial_fraction)

    def _set_charge(self, charge_mah: float) -> None:
        self._charge_mah = charge_mah
        self.fraction = charge_mah / self._capacity_mah

    def step(self, dt: float, motors_on: bool) -> None:
        """Advance by dt seconds of sim time."""
        current = self._active_a if motors_on else self._idle_a
        self.current_a = current
        # 1 A for 1 s is 1/3.6 mAh.
        charge = self._charge_mah - current * dt / 3.6
        charge = charge if charge > 0.0 else 0.0  # max(0, charge), NaN -> 0 too
        self._charge_mah = charge  # _set_charge, inline: this runs every physics step
        self.fraction = charge / self._capacity_mah

    def set_fraction(self, fraction: float) -> None:
        """Force the state of charge (fault injection: a low or dead battery)."""
        if not (math.isfinite(fraction) and 0.0 <= fraction <= 1.0):
            raise ValueError(f"battery fraction must be in [0, 1], got {fraction!r}")
        self._set_charge(self._capacity_mah * fraction)

    @property
    def consumed_mah(self) -> float:
        return self._capacity_mah - self._charge_mah

    @property
    def voltage_v(self) -> float:
        """Terminal voltage, V (open-circuit curve; no sag model)."""
        p = self.params
        return p.voltage_empty_v + (p.voltage_full_v - p.voltage_empty_v) * _curve(self.fraction)

    @property
    def remaining_s(self) -> float:
        """Time to empty at the current drawn in the last step, s (inf when no current)."""
        if self.current_a <= 0.0:
            return math.inf
        return self._charge_mah * 3.6 / self.current_a
