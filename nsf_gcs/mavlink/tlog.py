"""Telemetry log (.tlog) writer: the standard MAVLink capture format.

Each record is an 8-byte big-endian unsigned count of microseconds since the Unix epoch,
followed by the raw MAVLink frame bytes exactly as they crossed the wire, in both directions.
The time comes from `time_source` (default: the wall clock); a flight stamps its records with
its own clock as Unix time, so that a sped-up or lockstep flight's log has the durations the
vehicles lived, as their time_boot_ms stamps have.
pymavlink's `mavlink_connection(path)` / `mavlogdump.py`, MAVExplorer and QGroundControl read it.

Records are buffered in memory and written to the file when the buffer grows past
`max_buffer_bytes` or when `flush_if_due()` finds the last write older than
`flush_interval_s`; the owner calls `flush_if_due()` periodically (the link does every 0.25 s), so
a killed GCS loses at most about one second. `close()` writes everything.

This module does file I/O on purpose (it is the log); it holds no global state.
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

__all__ = ["TlogWriter"]

_TIMESTAMP = struct.Struct(">Q")


class TlogWriter:
    """Append time-stamped MAVLink frames to a .tlog file."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        flush_interval_s: float = 0.5,
        max_buffer_bytes: int = 256 * 1024,
        time_source: Callable[[], float] = time.time,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        if not 0.0 < flush_interval_s <= 1.0:
            raise ValueError(f"flush_interval_s must be in (0, 1] s, got {flush_interval_s}")
        if max_buffer_bytes < 1:
            raise ValueError(f"max_buffer_bytes must be >= 1, got {max_buffer_bytes}")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # Unbuffered binary file: our own bytearray is the buffer, so a flush is one write().
        self._file = open(self.path, "ab", buffering=0)  # noqa: SIM115 - closed in close()
        self._buffer = bytearray()
        self._stamp_time: float | None = None  # wall time of the last record and its stamp
        self._stamp = b""
        self._flush_interval_s = flush_interval_s
        self._max_buffer_bytes = max_buffer_bytes
        self.time = time_source  # Unix seconds of the next record
        self._monotonic = monotonic
        self._last_flush = monotonic()
        self.records_written = 0
        self.bytes_written = 0

    @property
    def closed(self) -> bool:
        return self._file.closed

    def write(self, frame: bytes | bytearray, wall_time_s: float | None = None) -> None:
        """Log one raw MAVLink frame (either direction) stamped `wall_time_s` (Unix s; default:
        the time source's now)."""
        if self._file.closed:
            raise ValueError(f"tlog {self.path} is closed")
        t = self.time() if wall_time_s is None else wall_time_s
        if t != self._stamp_time:  # the link stamps all frames of a datagram with one time
            self._stamp = _TIMESTAMP.pack(int(t * 1e6))
            self._stamp_time = t
        buffer = self._buffer  # grows in place (a bytearray)
        buffer += self._stamp
        buffer += frame
        self.records_written += 1
        if len(buffer) >= self._max_buffer_bytes:
            self.flush()

    def flush_if_due(self) -> bool:
        """Write the buffer when the last flush is older than flush_interval_s. True if written."""
        if self._buffer and self._monotonic() - self._last_flush >= self._flush_interval_s:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Hand every buffered record to the operating system now."""
        if self._buffer and not self._file.closed:
            data, self._buffer = self._buffer, bytearray()
            with memoryview(data) as view:
                while view:  # raw writes may be partial
                    n = self._file.write(view)
                    if not n:
                        raise OSError(f"tlog {self.path}: write made no progress")
                    view = view[n:]
            self.bytes_written += len(data)
        self._last_flush = self._monotonic()

    def close(self) -> None:
        if not self._file.closed:
            self.flush()
            self._file.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        self.close()
