"""Asking a vehicle for the telemetry streams the GCS uses, at the rates it uses them.

Ground stations do this at connect (SET_MESSAGE_INTERVAL) to spare the radio: an autopilot's
defaults serve every client at once, ours (and the emulator's) send ATTITUDE and
GLOBAL_POSITION_INT at 50 Hz beside LOCAL_POSITION_NED. What the GCS reads of them:

* LOCAL_POSITION_NED: the controller's state, every tick; never touched here (the vehicle's own
  rate, 50 Hz on ours, is what the control loop's timing and the link-loss rules expect).
* ATTITUDE: only the yaw, and only the MANUAL setpoints' compensator (every tick): left at the
  vehicle's rate then, 10 Hz otherwise (the tlog keeps a usable attitude trace).
* GLOBAL_POSITION_INT: the home altitude before a PX4 take-off when HOME_POSITION is missing,
  and the tlog's map trail: 5 Hz.

A request is a command like any other (ACKed, retried), but nothing depends on it being
honoured: a vehicle that refuses it, or never answers, flies with its own rates, and the
refusal is returned for the operator to read. After the flight the vehicle gets its own
rates back (`restore_streams`: interval 0, "the default"), so that a vehicle is left as the GCS
found it, for the next client on that link. Only backends that send MAVLink commands
themselves take part (`StreamRequesting`); MAVSDK sets its own rates.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from nsf_gcs.mavlink.decoders import MSG_ATTITUDE, MSG_GLOBAL_POSITION_INT, CommandAck
from nsf_gcs.runtime.commands import CommandError
from nsf_gcs.runtime.link import NoRouteError

__all__ = ["ATTITUDE_HZ", "GLOBAL_POSITION_HZ", "REQUEST_RETRIES", "StreamAnswers",
           "StreamRequesting", "request_streams", "restore_streams", "stream_rates"]

ATTITUDE_HZ = 10.0
GLOBAL_POSITION_HZ = 5.0
#: Attempts beyond the first per request: a lossy link gets its retries, a vehicle that never
#: answers costs (1 + this) command timeouts per stream, then it keeps its own rates.
REQUEST_RETRIES = 3

_NAMES = {MSG_ATTITUDE: "ATTITUDE", MSG_GLOBAL_POSITION_INT: "GLOBAL_POSITION_INT"}


@runtime_checkable
class StreamRequesting(Protocol):
    """A backend that can send SET_MESSAGE_INTERVAL (our own MAVLink stack)."""

    sysid: int

    async def set_message_interval(self, message_id: int, rate_hz: float | None, *,
                                   retries: int | None = None) -> CommandAck: ...  # fmt: skip


def stream_rates(manual_setpoints: bool) -> dict[int, float]:
    """{message id: rate Hz} to request; MANUAL setpoints steer on every ATTITUDE's yaw."""
    rates = {MSG_GLOBAL_POSITION_INT: GLOBAL_POSITION_HZ}
    if not manual_setpoints:
        rates[MSG_ATTITUDE] = ATTITUDE_HZ
    return rates


@dataclass
class StreamAnswers:
    """What a vehicle made of the requests: the streams it lowered, the refusals (each naming
    the stream and why)."""

    accepted: list[int] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)


async def request_streams(vehicle: StreamRequesting, rates: Mapping[int, float],
                          answers: StreamAnswers | None = None) -> StreamAnswers:  # fmt: skip
    """Ask for each stream's rate in turn, filling `answers` as they come (a caller that gives
    up waiting still knows what was lowered). Never raises a CommandError or NoRouteError: the
    vehicle flies either way (the runner asks once the preflight has settled every vehicle's
    route)."""
    answers = answers if answers is not None else StreamAnswers()
    for msg_id, rate_hz in rates.items():
        try:
            await vehicle.set_message_interval(msg_id, rate_hz, retries=REQUEST_RETRIES)
        except (CommandError, NoRouteError) as exc:
            answers.refused.append(f"{_NAMES.get(msg_id, msg_id)} at {rate_hz:g} Hz: {exc}")
        else:
            answers.accepted.append(msg_id)
    return answers


async def restore_streams(vehicle: StreamRequesting, msg_ids: Sequence[int]) -> list[str]:
    """Give the vehicle its own rates back for `msg_ids`; what could not be restored (a vehicle
    that does not answer keeps the lowered rate until it reboots)."""
    failed: list[str] = []
    for msg_id in msg_ids:
        try:
            await vehicle.set_message_interval(msg_id, None, retries=REQUEST_RETRIES)
        except (CommandError, NoRouteError) as exc:
            failed.append(f"{_NAMES.get(msg_id, msg_id)}: {exc}")
    return failed
