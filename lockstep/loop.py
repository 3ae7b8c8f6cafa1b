"""`VirtualTimeLoop`: an asyncio event loop whose clock is simulated time.

``loop.time()`` (and with it every ``asyncio.sleep``, ``call_later``, ``asyncio.timeout``) is a
virtual clock that moves only when the loop has nothing left to do: all ready callbacks ran,
every datagram of the in-memory network (``lockstep.network``) was delivered and handled.
Then it jumps to the next timer. So simulated time advances exactly when every participant
has done what was due at the current instant, which is lockstep: the outcome of a run depends
on its inputs only, never on how fast or how busy the CPU is, and it runs as fast as the
computation allows (or, with `max_speedup`, no faster than that many virtual seconds per wall
second, for a flight someone wants to watch; pacing changes when things happen in wall time,
never in virtual time).

UDP (``create_datagram_endpoint``) is in memory. Real file descriptors still work for what a
process needs regardless (the self-pipe that delivers signals and results of executor
threads): they are polled at most every `REAL_POLL_INTERVAL_S` of wall time while there is
work, and waited on whenever the loop would otherwise block. While executor work is pending
the loop waits for it in real time instead of jumping ahead, so a thread's result arrives at
the virtual instant it was asked for (unless it takes longer than the next timer's delay).
TCP is not emulated: ``create_connection`` / ``create_server`` raise.
"""

from __future__ import annotations

import asyncio
import math
import selectors
import time
from collections.abc import Callable, Coroutine
from typing import Any, TypeVar

from lockstep.network import MemoryDatagramTransport, MemoryNetwork

__all__ = ["REAL_POLL_INTERVAL_S", "LockstepError", "VirtualTimeLoop", "run"]

T = TypeVar("T")

#: While callbacks are ready, real file descriptors (signals, threads) are polled at most this
#: often in wall time: a system call per loop iteration would cost more than the simulation.
REAL_POLL_INTERVAL_S = 0.002


class LockstepError(RuntimeError):
    """Something was asked of the virtual-time loop that it cannot do in lockstep."""


class _VirtualSelector(selectors.BaseSelector):
    """The loop's selector: real registrations, but a wait becomes a jump of virtual time."""

    def __init__(self, loop: VirtualTimeLoop) -> None:
        self._real = selectors.DefaultSelector()
        self._loop = loop
        self._last_poll = -math.inf

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def get_map(self) -> Any:
        return self._real.get_map()

    def close(self) -> None:
        self._real.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        # Called once per loop iteration: the two common cases (work is ready; the clock jumps
        # with nothing real to wait for) are spelled out, without a call per step.
        loop = self._loop
        if timeout is None:
            # Nothing is scheduled and nothing is ready: only the outside world (a signal, a
            # thread) can make anything happen. Wait for it as any loop would.
            return self._real_select(None)
        if time.monotonic() - self._last_poll >= REAL_POLL_INTERVAL_S or loop.pending_threads:
            return self._select_real_first(timeout)
        if timeout > 0.0 and loop.max_speedup is None:
            loop._virtual_now += timeout  # loop.advance(timeout), as below
            loop.jumps += 1
        elif timeout > 0.0:
            return self._select_real_first(timeout)
        return []

    def _select_real_first(self, timeout: float) -> list[tuple[selectors.SelectorKey, int]]:
        """`select` when real file descriptors are due a look (or threads or pacing give real
        time): the outside world first, then the virtual clock's jump."""
        loop = self._loop
        if timeout <= 0.0:
            return self._poll()
        if loop.pending_threads:
            # Executor work reports through the self-pipe: give it real time, up to the
            # timer's delay, before the virtual clock moves.
            events = self._real_select(timeout)
            if events:
                return events
        else:
            events = self._poll()
            if events:
                return events
            paced = loop.wall_time_until(loop.time() + timeout)
            if paced > 0.0:
                events = self._real_select(paced)
                if events:
                    return events  # the clock moves on at the next iteration
        loop.advance(timeout)
        return []

    def _poll(self) -> list[tuple[selectors.SelectorKey, int]]:
        now = time.monotonic()
        if now - self._last_poll < REAL_POLL_INTERVAL_S:
            return []
        return self._real_select(0.0)

    def _real_select(self, timeout: float | None) -> list[tuple[selectors.SelectorKey, int]]:
        events = self._real.select(timeout)
        self._last_poll = time.monotonic()
        return events


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """See the module docstring. `max_speedup`: at most that many virtual seconds per wall
    second (None: as fast as possible)."""

    def __init__(self, *, max_speedup: float | None = None) -> None:
        self._virtual_now = 0.0
        self.max_speedup = max_speedup
        self.pending_threads = 0
        self.jumps = 0  # how often the clock moved
        self._wall_origin = time.monotonic()
        super().__init__(_VirtualSelector(self))
        if max_speedup is not None and not (math.isfinite(max_speedup) and max_speedup > 0.0):
            self.close()  # the base class opened its self-pipe already
            raise ValueError(f"max_speedup must be a finite number > 0 or None, got "
                             f"{max_speedup!r}")  # fmt: skip
        self.network = MemoryNetwork(self)

    # --- the clock ---------------------------------------------------------------------------
    def time(self) -> float:
        return self._virtual_now

    def advance(self, seconds: float) -> None:
        """Move the virtual clock on (the selector does it when the loop would wait)."""
        if seconds > 0.0:
            self._virtual_now += seconds
            self.jumps += 1

    def wall_time_until(self, virtual_t: float) -> float:
        """Wall seconds to wait before virtual time may reach `virtual_t` (pacing; 0 when
        unpaced or late)."""
        if self.max_speedup is None:
            return 0.0
        due = self._wall_origin + virtual_t / self.max_speedup
        return max(0.0, due - time.monotonic())

    @property
    def wall_elapsed_s(self) -> float:
        return time.monotonic() - self._wall_origin

    # --- threads -------------------------------------------------------------------------------
    def run_in_executor(self, executor: Any, func: Callable[..., T],  # type: ignore[override]
                        *args: Any) -> asyncio.Future[T]:  # fmt: skip
        future = super().run_in_executor(executor, func, *args)
        self.pending_threads += 1

        def finished(_: asyncio.Future[T]) -> None:
            self.pending_threads -= 1

        future.add_done_callback(finished)
        return future

    # --- networking ----------------------------------------------------------------------------
    async def create_datagram_endpoint(  # type: ignore[override]
        self,
        protocol_factory: Callable[[], asyncio.DatagramProtocol],
        local_addr: tuple[str, int] | None = None,
        remote_addr: tuple[str, int] | None = None,
        *,
        sock: Any = None,
        **_options: Any,
    ) -> tuple[asyncio.DatagramTransport, asyncio.DatagramProtocol]:
        """An endpoint on the in-memory network (family, reuse and broadcast options do not
        apply there and are ignored)."""
        if sock is not None:
            raise LockstepError("lockstep: a real socket cannot join the in-memory network; "
                                "give local_addr / remote_addr instead")  # fmt: skip
        protocol = protocol_factory()
        local = local_addr if local_addr is not None else ("127.0.0.1", 0)
        remote = None if remote_addr is None else (str(remote_addr[0]), int(remote_addr[1]))
        transport = MemoryDatagramTransport(self.network, protocol,
                                            (str(local[0]), int(local[1])), remote)  # fmt: skip
        protocol.connection_made(transport)
        return transport, protocol

    async def create_connection(self, *_args: Any, **_kwargs: Any) -> Any:
        raise LockstepError("lockstep: TCP is not emulated; use UDP links (udpin:// or "
                            "udpout://)")  # fmt: skip

    async def create_server(self, *_args: Any, **_kwargs: Any) -> Any:
        raise LockstepError("lockstep: TCP is not emulated; use UDP links (udpin:// or "
                            "udpout://)")  # fmt: skip


def run(main: Coroutine[Any, Any, T], *, max_speedup: float | None = None) -> T:
    """`asyncio.run` on a new VirtualTimeLoop (see the module docstring)."""
    with asyncio.Runner(loop_factory=lambda: VirtualTimeLoop(max_speedup=max_speedup)) as runner:
        return runner.run(main)
