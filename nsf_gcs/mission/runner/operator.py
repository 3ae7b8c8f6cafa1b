"""`OperatorChannel`: the one way an operator acts on a flight (console keys, signals).

* `hold()`: every formation holds where it is until `resume()`, at most
  ``[runtime] operator_hold_max_s`` (then everything lands: a forgotten hold must not run the
  batteries down in the air). Refused, with the reason, when nothing is being driven (before
  form-up, after the reference, while landing) or a hold is already on.
* `resume()`: ends an operator hold (the reference continues where it paused); refused when
  there is none.
* `land(reason)`: land everything now and end the flight as interrupted (exit 4). Always
  accepted, also before the flight started, which then does not start.
* `vehicle(sysid, action)`: hold, land or return one vehicle (`runner.vehicle_actions`).

The channel exists before the flight (signal handlers are installed first); the runner attaches
itself to it for the hold and resume decisions, which depend on its phase.
"""

from __future__ import annotations

import asyncio
from typing import Protocol

__all__ = ["HoldTarget", "OperatorChannel"]


class HoldTarget(Protocol):
    """What decides on operator holds: the running flight."""

    def operator_hold(self) -> str | None:
        """Start a hold; None when done, else why not."""
        ...

    def operator_resume(self) -> str | None:
        """End the hold; None when done, else why not."""
        ...

    def operator_vehicle(self, sysid: int, action: str) -> str | None:
        """Act on one vehicle; None when started, else why not."""
        ...


class OperatorChannel:
    def __init__(self) -> None:
        self._target: HoldTarget | None = None
        self.landing = asyncio.Event()  # set once a land request came in
        self.land_reason = ""

    def attach(self, target: HoldTarget | None) -> None:
        self._target = target

    def hold(self) -> str | None:
        if self._target is None:
            return "nothing is flying"
        return self._target.operator_hold()

    def resume(self) -> str | None:
        if self._target is None:
            return "nothing is flying"
        return self._target.operator_resume()

    def vehicle(self, sysid: int, action: str) -> str | None:
        if self._target is None:
            return "nothing is flying"
        return self._target.operator_vehicle(sysid, action)

    def land(self, reason: str) -> None:
        if not self.landing.is_set():  # the first reason is the one reported
            self.land_reason = reason
            self.landing.set()
