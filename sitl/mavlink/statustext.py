"""STATUSTEXT with MAVLink 2's chunking: a text longer than the 50-character field is sent as
several messages with the same non-zero ``id`` and ``chunk_seq`` 0, 1, ...; the last chunk is
shorter than 50 characters (NUL-terminated), an empty one if the text fills its chunks exactly
(the MAVLink spec's end marker). A text that fits is one message with id 0, as PX4 sends it."""

from __future__ import annotations

from pymavlink.dialects.v20 import common

STATUSTEXT_LEN = 50
#: Longer texts are cut here (5 chunks): no emulator message comes near it.
MAX_TEXT_LEN = 250


class StatusTextWriter:
    """Builds STATUSTEXT messages; keeps the chunk id sequence (1..65535, then 1 again)."""

    def __init__(self) -> None:
        self._last_id = 0

    def messages(self, severity: int, text: str) -> list[object]:
        raw = text.encode("ascii", errors="replace")[:MAX_TEXT_LEN]
        if len(raw) <= STATUSTEXT_LEN:
            return [common.MAVLink_statustext_message(severity, raw, 0, 0)]
        self._last_id = self._last_id % 0xFFFF + 1
        chunks = [raw[i:i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
        if len(chunks[-1]) == STATUSTEXT_LEN:
            chunks.append(b"")
        return [common.MAVLink_statustext_message(severity, chunk, self._last_id, seq)
                for seq, chunk in enumerate(chunks)]
