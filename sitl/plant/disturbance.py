"""Seeded disturbances: horizontal wind with first-order Gauss-Markov gusts, and white
measurement noise. All randomness comes from an injected ``np.random.Generator``.

Normal deviates are drawn in blocks and consumed one by one: one numpy call per block is much
cheaper than one per physics step, and the sequence stays reproducible for a given seed.
"""

from __future__ import annotations

import math

import numpy as np

_BLOCK = 512


class _NormalStream:
    """Standard normal deviates from ``rng``, drawn _BLOCK at a time."""

    __slots__ = ("_buf", "_i", "_rng")

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._buf: list[float] = []
        self._i = 0

    def next(self) -> float:
        if self._i >= len(self._buf):
            self._buf = self._rng.standard_normal(_BLOCK).tolist()
            self._i = 0
        value = self._buf[self._i]
        self._i += 1
        return value


class Wind:
    """Horizontal wind in the world ENU frame: a mean plus gusts.

    Each horizontal gust component is an Ornstein-Uhlenbeck process with standard deviation
    ``gust_std_m_s`` and correlation time ``gust_time_constant_s``, discretised exactly, so its
    statistics do not depend on the step size. Zero gust std means no random draws at all.
    """

    __slots__ = (
        "_gust_e",
        "_gust_n",
        "_normals",
        "_phi",
        "_phi_dt",
        "gust_std_m_s",
        "gust_time_constant_s",
        "mean_east_m_s",
        "mean_north_m_s",
    )

    def __init__(
        self,
        rng: np.random.Generator,
        mean_east_m_s: float = 0.0,
        mean_north_m_s: float = 0.0,
        gust_std_m_s: float = 0.0,
        gust_time_constant_s: float = 2.0,
    ) -> None:
        self._normals = _NormalStream(rng)
        self._gust_e = 0.0
        self._gust_n = 0.0
        self._phi_dt = -1.0
        self._phi = 0.0
        self.mean_east_m_s = 0.0
        self.mean_north_m_s = 0.0
        self.gust_std_m_s = 0.0
        self.gust_time_constant_s = 2.0
        self.set(mean_east_m_s, mean_north_m_s, gust_std_m_s, gust_time_constant_s)

    def set(
        self,
        mean_east_m_s: float,
        mean_north_m_s: float,
        gust_std_m_s: float = 0.0,
        gust_time_constant_s: float = 2.0,
    ) -> None:
        """Change the wind (scenario or fault injection). Speeds in m/s, time constant in s."""
        for name, value in (
            ("mean_east_m_s", mean_east_m_s),
            ("mean_north_m_s", mean_north_m_s),
            ("gust_std_m_s", gust_std_m_s),
            ("gust_time_constant_s", gust_time_constant_s),
        ):
            if not math.isfinite(value):
                raise ValueError(f"wind {name} must be finite, got {value!r}")
        if gust_std_m_s < 0.0:
            raise ValueError(f"wind gust_std_m_s must be >= 0, got {gust_std_m_s!r}")
        if gust_time_constant_s <= 0.0:
            raise ValueError(
                f"wind gust_time_constant_s must be > 0, got {gust_time_constant_s!r}"
            )
        self.mean_east_m_s = float(mean_east_m_s)
        self.mean_north_m_s = float(mean_north_m_s)
        self.gust_std_m_s = float(gust_std_m_s)
        self.gust_time_constant_s = float(gust_time_constant_s)
        self._phi_dt = -1.0
        if gust_std_m_s == 0.0:
            self._gust_e = self._gust_n = 0.0

    def step(self, dt: float) -> tuple[float, float]:
        """Advance the gusts by dt s; return the wind (east, north) in m/s."""
        sigma = self.gust_std_m_s
        if sigma > 0.0:
            if dt != self._phi_dt:
                self._phi = math.exp(-dt / self.gust_time_constant_s)
                self._phi_dt = dt
            phi = self._phi
            k = sigma * math.sqrt(1.0 - phi * phi)
            self._gust_e = phi * self._gust_e + k * self._normals.next()
            self._gust_n = phi * self._gust_n + k * self._normals.next()
        return self.mean_east_m_s + self._gust_e, self.mean_north_m_s + self._gust_n

    @property
    def current(self) -> tuple[float, float]:
        """Wind (east, north) in m/s as of the last step."""
        return self.mean_east_m_s + self._gust_e, self.mean_north_m_s + self._gust_n


class MeasurementNoise:
    """White Gaussian noise added to a reported position (m) and velocity (m/s), per axis."""

    __slots__ = ("_normals", "position_std_m", "velocity_std_m_s")

    def __init__(
        self, rng: np.random.Generator, position_std_m: float = 0.0, velocity_std_m_s: float = 0.0
    ) -> None:
        if not (math.isfinite(position_std_m) and position_std_m >= 0.0):
            raise ValueError(f"position_std_m must be >= 0, got {position_std_m!r}")
        if not (math.isfinite(velocity_std_m_s) and velocity_std_m_s >= 0.0):
            raise ValueError(f"velocity_std_m_s must be >= 0, got {velocity_std_m_s!r}")
        self._normals = _NormalStream(rng)
        self.position_std_m = position_std_m
        self.velocity_std_m_s = velocity_std_m_s

    def sample(self, std: float, n: int) -> list[float]:
        """n independent deviates of standard deviation ``std`` (zeros without a draw if 0)."""
        if std == 0.0:
            return [0.0] * n
        return [std * self._normals.next() for _ in range(n)]
