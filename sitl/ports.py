"""Free UDP ports on loopback, for starting vehicles where nothing else listens."""

from __future__ import annotations

import random
import socket

from sitl.errors import SitlError

__all__ = ["NoFreePortsError", "free_port_block"]


class NoFreePortsError(SitlError, RuntimeError):
    """No block of consecutive free UDP ports was found."""


def free_port_block(n: int, host: str = "127.0.0.1", tries: int = 50) -> int:
    """A base port with base .. base + n - 1 free for UDP on `host` right now (each bound once
    and released: another process may still take one before it is used)."""
    for _ in range(tries):
        base = random.randrange(20000, 60000 - n)
        socks: list[socket.socket] = []
        try:
            for port in range(base, base + n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind((host, port))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise NoFreePortsError(f"no block of {n} free UDP ports found on {host}")
