"""Connection URL parsing: the accepted forms and clear errors for the rest."""

import pytest

from nsf_gcs.runtime.urls import LinkUrlError, Transport, parse_link_url


@pytest.mark.parametrize(
    ("url", "transport", "host", "port"),
    [
        ("udpin://0.0.0.0:14540", Transport.UDP_IN, "0.0.0.0", 14540),
        ("udp://:14540", Transport.UDP_IN, "0.0.0.0", 14540),
        ("udp://127.0.0.1:14541", Transport.UDP_IN, "127.0.0.1", 14541),
        ("udpout://127.0.0.1:14580", Transport.UDP_OUT, "127.0.0.1", 14580),
        ("tcp://localhost:5760", Transport.TCP_OUT, "localhost", 5760),
        ("tcpout://127.0.0.1:5770", Transport.TCP_OUT, "127.0.0.1", 5770),
        ("tcpin://127.0.0.1:5760", Transport.TCP_IN, "127.0.0.1", 5760),
        ("UDPIN://[::1]:14550", Transport.UDP_IN, "::1", 14550),
    ],
)
def test_accepted_forms(url: str, transport: Transport, host: str, port: int) -> None:
    parsed = parse_link_url(url)
    assert (parsed.transport, parsed.host, parsed.port, parsed.url) == (transport, host, port, url)
    assert parsed.listens == (transport in (Transport.UDP_IN, Transport.TCP_IN))


def test_str_is_canonical() -> None:
    assert str(parse_link_url("udp://:14540")) == "udpin://0.0.0.0:14540"
    assert str(parse_link_url("udpin://[::1]:1")) == "udpin://[::1]:1"


@pytest.mark.parametrize(
    ("url", "why"),
    [
        ("", "empty"),
        ("127.0.0.1:14540", "missing '<scheme>://'"),
        ("serial:///dev/ttyUSB0:57600", "unsupported scheme 'serial'"),
        ("udpin://0.0.0.0", "missing ':port'"),
        ("udpin://0.0.0.0:abc", "port 'abc' is not a number"),
        ("udpin://0.0.0.0:70000", "outside 1..65535"),
        ("udpin://0.0.0.0:0", "outside 1..65535"),
        ("udpout://:14540", "needs a host"),
        ("udpin://bad_host!:14540", "neither an IP address nor a hostname"),
        ("udpin://host:14540/path", "only host:port"),
    ],
)
def test_errors_name_the_url_and_the_allowed_forms(url: str, why: str) -> None:
    with pytest.raises(LinkUrlError) as info:
        parse_link_url(url)
    text = str(info.value)
    assert why in text
    assert repr(url) in text
    assert "udpin://host:port" in text
