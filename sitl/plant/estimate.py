"""The measured estimate a plant reports, shared by the kinds whose estimate is a record of
plain floats (quad, differential rover): a fresh copy on request, or one record reused at
every step of the autopilot so that a step allocates nothing."""

from __future__ import annotations

from typing import Generic, TypeVar

from sitl.plant.disturbance import MeasurementNoise

E = TypeVar("E")


class MeasuredPlant(Generic[E]):
    """Base of a plant whose true state is the record ``_truth``; the subclass makes a record
    of its type in ``_new_estimate`` and draws its noise into one in ``_measure_into``."""

    noise: MeasurementNoise
    _truth: E
    _noisy_estimate: E

    def estimate(self) -> E:
        """The measured state in plain floats, a new record (the same noise draws, in the same
        order, as ``live_estimate``)."""
        est = self._new_estimate()
        self._measure_into(est)
        return est

    def live_estimate(self) -> E:
        """:meth:`estimate` without a new object per call, for the autopilot's every step: a
        record that later calls and steps update in place (read it, do not keep it). Without
        measurement noise it is the plant's own state record, so a step costs no copy."""
        n = self.noise
        if n.position_std_m > 0.0 or n.velocity_std_m_s > 0.0:
            self._measure_into(self._noisy_estimate)
            return self._noisy_estimate
        return self._truth

    def _new_estimate(self) -> E:
        """A record to measure into (any values: ``_measure_into`` sets every field). Built by
        its constructor: a compiled record class has no ``__new__`` without arguments."""
        raise NotImplementedError

    def _measure_into(self, est: E) -> None:
        """The true state with the measurement noise, into every field of ``est``."""
        raise NotImplementedError
