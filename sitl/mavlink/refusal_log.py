"""Rate-limited warnings about input a vehicle refused (unsigned frames, floods).

A flood must not flood the log: the first refusal is logged at once, then at most one line per
`period_s` of sim time (sim time so that a lockstep run logs the same lines every time), each
with the counts since the previous line and the last sender of each kind. The totals are in
the endpoint's counters; this only tells the operator that it is happening and from where.
"""

from __future__ import annotations

import logging
from collections import Counter

#: Sim seconds between two refusal lines of one vehicle.
REFUSAL_LOG_PERIOD_S = 5.0


def _address(sender: object) -> str:
    if isinstance(sender, tuple) and len(sender) == 2:
        return f"{sender[0]}:{sender[1]}"
    return str(sender)


class RefusalLog:
    """Refusals of one vehicle, summarised into at most one warning per period."""

    def __init__(self, logger: logging.Logger, sysid: int,
                 period_s: float = REFUSAL_LOG_PERIOD_S) -> None:  # fmt: skip
        self._log = logger
        self._sysid = sysid
        self._period_s = period_s
        self._next_s = float("-inf")
        self._since_s: float | None = None
        self._counts: Counter[str] = Counter()
        self._senders: dict[str, object] = {}

    def note(self, now_s: float, reason: str, sender: object) -> None:
        """Count one refusal for `reason` from `sender`; log if a line is due."""
        self._counts[reason] += 1
        self._senders[reason] = sender
        if self._since_s is None:
            self._since_s = now_s
        if now_s >= self._next_s:
            self._flush(now_s)

    def _flush(self, now_s: float) -> None:
        parts = [f"{n} {reason} (the last from {_address(self._senders[reason])})"
                 for reason, n in self._counts.items()]  # fmt: skip
        since = self._since_s if self._since_s is not None else now_s
        self._log.warning("vehicle %d refused, since t = %.1f s: %s", self._sysid, since,
                          "; ".join(parts))  # fmt: skip
        self._counts.clear()
        self._senders.clear()
        self._since_s = None
        self._next_s = now_s + self._period_s
