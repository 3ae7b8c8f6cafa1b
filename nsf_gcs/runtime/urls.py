"""Connection URLs in MAVSDK / MAVProxy style, parsed into a validated `LinkUrl`.

    udpin://HOST:PORT    bind HOST:PORT and learn each vehicle's address from its first packet
    udp://HOST:PORT      same as udpin (MAVSDK's meaning); HOST may be empty: udp://:14540
    udpout://HOST:PORT   send to HOST:PORT from an ephemeral local port
    tcp://HOST:PORT      connect to a TCP server (alias tcpout://), e.g. ArduPilot SITL :5760
    tcpin://HOST:PORT    listen for TCP clients, one peer per accepted connection
"""

from __future__ import annotations

import enum
import ipaddress
import re
from dataclasses import dataclass

from nsf_gcs.runtime.errors import GcsRuntimeError

__all__ = ["LinkUrl", "LinkUrlError", "Transport", "parse_link_url"]

_ALLOWED = "udpin://host:port, udp://host:port, udpout://host:port, tcp://host:port, " \
    "tcpout://host:port, tcpin://host:port"  # fmt: skip
_HOSTNAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
                       r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")  # fmt: skip


class LinkUrlError(GcsRuntimeError, ValueError):
    """A connection URL that cannot be used; the message names the URL and what is allowed."""


class Transport(enum.Enum):
    UDP_IN = "udpin"
    UDP_OUT = "udpout"
    TCP_OUT = "tcpout"
    TCP_IN = "tcpin"


_SCHEMES = {
    "udpin": Transport.UDP_IN,
    "udp": Transport.UDP_IN,
    "udpout": Transport.UDP_OUT,
    "tcp": Transport.TCP_OUT,
    "tcpout": Transport.TCP_OUT,
    "tcpin": Transport.TCP_IN,
}
_LISTENING = (Transport.UDP_IN, Transport.TCP_IN)


@dataclass(frozen=True, slots=True)
class LinkUrl:
    """A parsed connection URL; `url` keeps the original text for messages."""

    transport: Transport
    host: str
    port: int
    url: str

    @property
    def listens(self) -> bool:
        return self.transport in _LISTENING

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.transport.value}://{host}:{self.port}"


def _fail(url: str, why: str) -> LinkUrlError:
    return LinkUrlError(f"bad connection URL {url!r}: {why}; allowed forms: {_ALLOWED}")


def parse_link_url(url: str) -> LinkUrl:
    """Parse a connection URL; raises LinkUrlError naming the URL and the allowed forms."""
    if not isinstance(url, str) or not url.strip():
        raise _fail(str(url), "empty")
    text = url.strip()
    scheme, sep, rest = text.partition("://")
    if not sep:
        raise _fail(url, "missing '<scheme>://'")
    transport = _SCHEMES.get(scheme.lower())
    if transport is None:
        raise _fail(url, f"unsupported scheme {scheme!r} (serial links are not supported)")
    if "/" in rest or "?" in rest or "@" in rest:
        raise _fail(url, "only host:port may follow the scheme")
    if rest.startswith("["):  # [IPv6]:port
        host, bracket, port_text = rest[1:].partition("]")
        if not bracket or not port_text.startswith(":"):
            raise _fail(url, "IPv6 hosts are written [addr]:port")
        port_text = port_text[1:]
    else:
        host, colon, port_text = rest.rpartition(":")
        if not colon:
            raise _fail(url, "missing ':port'")
    if not port_text.isdigit():
        raise _fail(url, f"port {port_text!r} is not a number")
    port = int(port_text)
    if not 1 <= port <= 65535:
        raise _fail(url, f"port {port} is outside 1..65535")
    if not host:
        if transport not in _LISTENING:
            raise _fail(url, f"{transport.value} needs a host to send to")
        host = "0.0.0.0"
    else:
        try:
            ipaddress.ip_address(host)
        except ValueError:
            if not _HOSTNAME.match(host):
                raise _fail(url, f"host {host!r} is neither an IP address nor a hostname") from None
    return LinkUrl(transport, host, port, url)
