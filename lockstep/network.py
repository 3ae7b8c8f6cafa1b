"""In-memory UDP for the virtual-time loop: datagrams between endpoints of one process.

A datagram sent to an address some endpoint of the network is bound to is handed to that
endpoint's protocol by a callback of the loop (``loop.call_soon``): in order, in a later
callback of the same loop iteration or the next one, never re-entrantly, and always before the
loop's time can move on (the loop advances its clock only when nothing is ready to run).
Datagrams sent one after the other, with no other callback scheduled between them, share one
such callback (a delivery batch): the same order as a callback each, without a Handle and a
turn of the loop per datagram (an emulator step sends one per vehicle). A batch runs in the
context (contextvars) of its first datagram's sender. So a reply is received at the
same virtual instant as the request it answers, and nothing is ever lost in flight: that is
what makes a lockstep flight reproducible. Loss, latency and reordering are the emulator's
fault layer's job, which works in (virtual) sim time on top of this.

Addresses are (host, port) pairs as UDP has them. "localhost" means 127.0.0.1; an endpoint
bound to 0.0.0.0 receives what is sent to its port on any host; port 0 asks for a free port.
A datagram to an address nobody is bound to is dropped and counted, as UDP drops it.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["MAX_DATAGRAM_BYTES", "MemoryDatagramTransport", "MemoryNetwork", "NetworkStats"]

Address = tuple[str, int]
Receiver = Callable[[bytes, Address], None]

#: The largest UDP payload over IPv4; larger datagrams are refused as the kernel refuses them.
MAX_DATAGRAM_BYTES = 65507
_WILDCARD = "0.0.0.0"
_EPHEMERAL_PORTS = (49152, 65535)


@dataclass
class NetworkStats:
    delivered: int = 0
    undeliverable: int = 0  # sent to an address nobody is bound to
    oversized: int = 0
    bytes_delivered: int = 0


def _normal_host(host: str) -> str:
    return "127.0.0.1" if host == "localhost" else host


class MemoryNetwork:
    """The bound endpoints of one loop and the delivery between them."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop = loop
        self._bound: dict[Address, Receiver] = {}
        self._next_port = _EPHEMERAL_PORTS[0]
        self.stats = NetworkStats()
        # The loop's queue of ready callbacks (asyncio's own deque), read to tell whether the
        # newest delivery batch is still the last thing scheduled; None on a loop without one
        # (then every datagram gets a callback of its own, as call_soon gives it).
        ready = getattr(loop, "_ready", None)
        self._ready: deque[Any] | None = ready if isinstance(ready, deque) else None
        self._batch: list[tuple[Receiver, bytes, Address]] = []
        self._batch_handle: asyncio.Handle | None = None

    def bind(self, address: Address, receiver: Receiver) -> Address:
        """Bind `receiver` to `address` (port 0: a free ephemeral port); returns the address.

        Raises OSError (errno 98, EADDRINUSE) when the address is taken, as bind(2) does.
        """
        host, port = _normal_host(address[0]), int(address[1])
        if port == 0:
            port = self._free_port(host)
        if self._taken(host, port):
            raise OSError(98, f"in-memory UDP: address {host}:{port} already in use")
        self._bound[(host, port)] = receiver
        return (host, port)

    def _taken(self, host: str, port: int) -> bool:
        """As bind(2) without SO_REUSEADDR: a wildcard bind clashes with any bind of its
        port, and the other way round."""
        if (host, port) in self._bound or (_WILDCARD, port) in self._bound:
            return True
        return host == _WILDCARD and any(p == port for _, p in self._bound)

    def _free_port(self, host: str) -> int:
        low, high = _EPHEMERAL_PORTS
        for _ in range(high - low + 1):
            port = self._next_port
            self._next_port = low if port >= high else port + 1
            if not self._taken(host, port):
                return port
        raise OSError(98, "in-memory UDP: no free ephemeral port")

    def unbind(self, address: Address) -> None:
        self._bound.pop(address, None)

    def send(self, source: Address, destination: Address, data: bytes) -> None:
        """Queue `data` for whoever is bound to `destination` (dropped if nobody is)."""
        if len(data) > MAX_DATAGRAM_BYTES:
            self.stats.oversized += 1
            return
        bound = self._bound
        # The address as given first: it is nearly always already normal (a bound endpoint's
        # own address); bind() stores only normal hosts, so a hit is the same endpoint.
        receiver = bound.get(destination)
        if receiver is None:
            port = destination[1]
            receiver = bound.get((_normal_host(destination[0]), port)) or \
                bound.get((_WILDCARD, port))  # fmt: skip
        if receiver is None:
            self.stats.undeliverable += 1
            return
        stats = self.stats
        stats.delivered += 1
        stats.bytes_delivered += len(data)
        ready = self._ready
        if ready is None:
            self.loop.call_soon(receiver, data, source)
        elif ready and ready[-1] is self._batch_handle:
            # Nothing was scheduled since the batch's callback (and it has not run: it would
            # have left the queue): this datagram is delivered right after the batch's last.
            self._batch.append((receiver, data, source))
        else:
            self._batch = [(receiver, data, source)]
            self._batch_handle = self.loop.call_soon(self._deliver, self._batch)

    def _deliver(self, batch: list[tuple[Receiver, bytes, Address]]) -> None:
        """Hand a batch's datagrams to their receivers, in order; a receiver's exception is
        reported to the loop's exception handler as a callback's would be, and the rest of the
        batch is still delivered."""
        for i, (receiver, data, source) in enumerate(batch):
            try:
                receiver(data, source)
            except (SystemExit, KeyboardInterrupt):
                self._requeue(batch[i + 1:])
                raise
            except BaseException as exc:  # noqa: BLE001 - what asyncio's Handle catches
                self.loop.call_exception_handler({
                    "message": f"Exception in callback {receiver!r}({source!r})",
                    "exception": exc,
                })  # fmt: skip

    def _requeue(self, rest: list[tuple[Receiver, bytes, Address]]) -> None:
        """The undelivered rest of a batch whose receiver stopped the loop: first of the next
        iteration, where their callbacks would have been."""
        if rest and self._ready is not None:
            self._ready.appendleft(asyncio.Handle(self._deliver, (rest,), self.loop))


class MemoryDatagramTransport(asyncio.DatagramTransport):
    """asyncio's DatagramTransport over a MemoryNetwork, for loop.create_datagram_endpoint."""

    def __init__(self, network: MemoryNetwork, protocol: asyncio.DatagramProtocol,
                 local: Address, remote: Address | None) -> None:  # fmt: skip
        super().__init__()
        self._network = network
        self._protocol = protocol
        self._remote = remote
        self._closing = False
        self._local = network.bind(local, self._receive)

    def _receive(self, data: bytes, source: Address) -> None:
        if not self._closing:
            self._protocol.datagram_received(data, source)

    def sendto(self, data: bytes | bytearray | memoryview, addr: Any = None) -> None:
        if self._closing:
            return
        destination = self._remote if addr is None else (str(addr[0]), int(addr[1]))
        if destination is None:
            raise ValueError("in-memory UDP: sendto() without an address on an unconnected "
                             "endpoint")  # fmt: skip
        # A copy: the caller may reuse its buffer before the datagram is delivered.
        self._network.send(self._local, destination, bytes(data))

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        if name == "sockname":
            return self._local
        if name == "peername":
            return self._remote
        return default

    def is_closing(self) -> bool:
        return self._closing

    def close(self) -> None:
        if self._closing:
            return
        self._closing = True
        self._network.unbind(self._local)
        self._network.loop.call_soon(self._protocol.connection_lost, None)

    def abort(self) -> None:
        self.close()

    def get_write_buffer_size(self) -> int:
        return 0
