"""The virtual-time loop: the clock moves only when nothing is left to do, in-memory UDP delivers
at the same instant and in order, threads and signals still work, and pacing only changes wall
time."""

from __future__ import annotations

import asyncio
import signal
import time

import pytest

import lockstep
from lockstep import LockstepError, VirtualTimeLoop


def test_sleeping_costs_no_wall_time_and_timers_fire_in_order() -> None:
    fired: list[tuple[str, float]] = []

    async def main() -> float:
        loop = asyncio.get_running_loop()
        for name, delay in (("c", 30.0), ("a", 0.5), ("b", 2.0)):
            loop.call_later(delay, lambda n=name: fired.append((n, loop.time())))
        await asyncio.sleep(3600.0)
        return loop.time()

    start = time.monotonic()
    assert lockstep.run(main()) == pytest.approx(3600.0)
    assert time.monotonic() - start < 30.0  # an hour of sleeping is not waited for
    assert fired == [("a", 0.5), ("b", 2.0), ("c", 30.0)]


def test_time_stands_still_while_work_is_ready() -> None:
    async def main() -> tuple[float, float, int]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        total = 0
        for _ in range(1000):  # ready work, however long, happens at one instant
            await asyncio.sleep(0)
            total += sum(range(1000))
        return t0, loop.time(), total

    t0, t1, _ = lockstep.run(main())
    assert t1 == t0


def test_timeouts_are_in_virtual_time() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        with pytest.raises(TimeoutError):
            async with asyncio.timeout(5.0):
                await asyncio.Event().wait()
        return loop.time()

    assert lockstep.run(main()) == pytest.approx(5.0)


class _Recorder(asyncio.DatagramProtocol):
    def __init__(self, name: str, log: list[tuple[str, bytes, float]]) -> None:
        self.name = name
        self.log = log
        self.transport: asyncio.DatagramTransport | None = None
        self.lost = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.log.append((self.name, data, asyncio.get_running_loop().time()))
        if data.startswith(b"ping") and self.transport is not None:
            self.transport.sendto(b"pong" + data[4:], addr)

    def connection_lost(self, exc: Exception | None) -> None:
        self.lost = True


def test_in_memory_udp_request_and_reply_at_the_same_instant_in_order() -> None:
    log: list[tuple[str, bytes, float]] = []

    async def main() -> tuple[tuple[str, int], tuple[str, int] | None]:
        loop = asyncio.get_running_loop()
        await asyncio.sleep(1.25)
        server, _ = await loop.create_datagram_endpoint(
            lambda: _Recorder("server", log), local_addr=("127.0.0.1", 14580))
        client, _ = await loop.create_datagram_endpoint(
            lambda: _Recorder("client", log), remote_addr=("localhost", 14580))
        for i in range(3):
            client.sendto(b"ping%d" % i)
        await asyncio.sleep(0.5)
        return server.get_extra_info("sockname"), client.get_extra_info("peername")

    sockname, peername = lockstep.run(main())
    assert sockname == ("127.0.0.1", 14580)
    assert peername == ("localhost", 14580)
    assert [(who, data) for who, data, _ in log] == [
        ("server", b"ping0"), ("server", b"ping1"), ("server", b"ping2"),
        ("client", b"pong0"), ("client", b"pong1"), ("client", b"pong2")]
    assert {t for _, _, t in log} == {1.25}


def test_in_memory_udp_binding_rules_and_dropped_datagrams() -> None:
    log: list[tuple[str, bytes, float]] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        any_host, protocol = await loop.create_datagram_endpoint(
            lambda: _Recorder("wildcard", log), local_addr=("0.0.0.0", 15000))
        with pytest.raises(OSError, match="already in use"):
            await loop.create_datagram_endpoint(
                lambda: _Recorder("twin", log), local_addr=("127.0.0.1", 15000))
        sender, _ = await loop.create_datagram_endpoint(lambda: _Recorder("sender", log))
        host, port = sender.get_extra_info("sockname")
        assert host == "127.0.0.1" and port >= 49152  # an ephemeral port
        sender.sendto(b"to the wildcard", ("127.0.0.1", 15000))
        sender.sendto(b"to nobody", ("127.0.0.1", 15001))
        sender.sendto(b"x" * 70_000, ("127.0.0.1", 15000))
        await asyncio.sleep(0.1)
        any_host.close()
        await asyncio.sleep(0)
        assert isinstance(protocol, _Recorder) and protocol.lost
        sender.sendto(b"after close", ("127.0.0.1", 15000))
        await asyncio.sleep(0.1)
        stats = loop.network.stats
        assert (stats.delivered, stats.undeliverable, stats.oversized) == (1, 2, 1)

    lockstep.run(main())
    assert [(who, data) for who, data, _ in log] == [("wildcard", b"to the wildcard")]


def test_datagrams_and_callbacks_keep_the_order_they_were_scheduled_in() -> None:
    """Datagrams sent back to back share a delivery callback: still in order with the other
    callbacks, never inside the sender's call, and a failing receiver stops no one else."""
    events: list[str] = []
    errors: list[BaseException] = []

    class Picky(_Recorder):
        def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
            events.append(data.decode())
            if data == b"bad":
                raise RuntimeError("refused")

    async def main() -> None:
        loop = asyncio.get_running_loop()
        loop.set_exception_handler(lambda _, context: errors.append(context["exception"]))
        await loop.create_datagram_endpoint(lambda: Picky("r", []),
                                            local_addr=("127.0.0.1", 15100))
        sender, _ = await loop.create_datagram_endpoint(
            asyncio.DatagramProtocol, remote_addr=("127.0.0.1", 15100))
        sender.sendto(b"d1")
        sender.sendto(b"bad")
        sender.sendto(b"d2")
        events.append("sent")
        loop.call_soon(events.append, "callback")
        sender.sendto(b"d3")
        await asyncio.sleep(0)
        await asyncio.sleep(0)

    lockstep.run(main())
    assert events == ["sent", "d1", "bad", "d2", "callback", "d3"]
    assert [str(e) for e in errors] == ["refused"]


def test_tcp_and_real_sockets_are_refused_with_a_reason() -> None:
    async def main() -> None:
        loop = asyncio.get_running_loop()
        with pytest.raises(LockstepError, match="TCP is not emulated"):
            await loop.create_connection(asyncio.Protocol, "127.0.0.1", 5760)
        with pytest.raises(LockstepError, match="TCP is not emulated"):
            await loop.create_server(asyncio.Protocol, "127.0.0.1", 5760)

    lockstep.run(main())


def test_executor_work_arrives_before_the_clock_jumps_past_it() -> None:
    async def main() -> tuple[str, float]:
        loop = asyncio.get_running_loop()
        result = await asyncio.wait_for(
            loop.run_in_executor(None, lambda: (time.sleep(0.05), "done")[1]), timeout=10.0)
        return result, loop.time()

    result, at = lockstep.run(main())
    assert result == "done"
    assert at < 10.0  # the timeout did not fire: virtual time waited for the thread


def test_a_signal_is_handled_while_the_clock_races() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        got = asyncio.Event()
        loop.add_signal_handler(signal.SIGUSR1, got.set)
        try:
            raised = False

            def physics_tick() -> None:  # a timer every virtual millisecond, as physics has
                nonlocal raised
                if loop.time() >= 1.0 and not raised:
                    # Raised once the clock races (a signal from a thread's timer could arrive,
                    # on a busy machine, before the clock first moved): the process's handler
                    # only writes to the loop's self-pipe, which the racing loop must still read.
                    raised = True
                    signal.raise_signal(signal.SIGUSR1)
                if not got.is_set():
                    loop.call_later(0.001, physics_tick)

            physics_tick()
            async with asyncio.timeout(1e7):  # virtual seconds: only the signal ends this
                await got.wait()
            return loop.time()
        finally:
            loop.remove_signal_handler(signal.SIGUSR1)

    assert lockstep.run(main()) > 1.0


def test_pacing_keeps_virtual_time_behind_the_limit_in_wall_time() -> None:
    async def main() -> float:
        loop = asyncio.get_running_loop()
        await asyncio.sleep(2.0)
        return loop.time()

    start = time.monotonic()
    assert lockstep.run(main(), max_speedup=20.0) == pytest.approx(2.0)
    assert time.monotonic() - start >= 2.0 / 20.0  # a lower bound holds on any machine


def test_max_speedup_must_be_positive() -> None:
    with pytest.raises(ValueError, match="max_speedup"):
        VirtualTimeLoop(max_speedup=0.0)


def test_the_same_program_gives_the_same_trace() -> None:
    """Two runs of a program of timers and datagrams interleave identically."""

    async def program() -> list[tuple[str, bytes, float]]:
        log: list[tuple[str, bytes, float]] = []
        loop = asyncio.get_running_loop()
        a, _ = await loop.create_datagram_endpoint(lambda: _Recorder("a", log),
                                                   local_addr=("127.0.0.1", 1000))
        b, _ = await loop.create_datagram_endpoint(lambda: _Recorder("b", log),
                                                   local_addr=("127.0.0.1", 1001))

        async def chatter(me: asyncio.DatagramTransport, to: int, period: float) -> None:
            for i in range(50):
                me.sendto(b"ping%d" % i, ("127.0.0.1", to))
                await asyncio.sleep(period)

        await asyncio.gather(chatter(a, 1001, 0.02), chatter(b, 1000, 0.03))
        return log

    first, second = lockstep.run(program()), lockstep.run(program())
    assert len(first) == 200
    assert first == second
