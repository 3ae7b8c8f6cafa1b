"""The progress line of a running campaign: cases done / total, outside the criteria, failed,
rate and ETA. One line rewritten in place on a terminal; plain lines (at most every
`plain_interval_s`, and the last) when the output is a file or a pipe."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["ProgressLine", "format_duration"]


def format_duration(seconds: float) -> str:
    seconds = max(0, round(seconds))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


class ProgressLine:
    def __init__(self, name: str, total: int, already_done: int, *,
                 stream: TextIO | None = None, plain_interval_s: float = 10.0) -> None:  # fmt: skip
        self.name = name
        self.total = total
        self.done = already_done
        self.already_done = already_done
        self.not_passed = 0
        self.failed = 0
        self.stream = stream or sys.stdout
        self.tty = self.stream.isatty()
        self.plain_interval_s = plain_interval_s
        self.started = time.monotonic()
        self._last_plain = -1e9
        self._width = 0

    def case_finished(self, passed: bool) -> None:
        self.done += 1
        self.not_passed += not passed
        self.show()

    def case_failed(self) -> None:
        self.done += 1
        self.failed += 1
        self.show()

    def line(self) -> str:
        elapsed = time.monotonic() - self.started
        flown = self.done - self.already_done
        text = (f"campaign {self.name}: {self.done}/{self.total} done, {self.not_passed} "
                f"outside criteria, {self.failed} failed")  # fmt: skip
        if flown and elapsed > 0.0:
            rate = flown / elapsed
            remaining = (self.total - self.done) / rate
            text += f", {60.0 * rate:.1f} cases/min, ETA {format_duration(remaining)}"
        return text + f" ({format_duration(elapsed)} elapsed)"

    def show(self, force: bool = False) -> None:
        text = self.line()
        if self.tty:
            self._width = max(self._width, len(text))
            self.stream.write("\r" + text.ljust(self._width))
            self.stream.flush()
            return
        now = time.monotonic()
        if force or self.done == self.total or now - self._last_plain >= self.plain_interval_s:
            self._last_plain = now
            self.stream.write(text + "\n")
            self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
