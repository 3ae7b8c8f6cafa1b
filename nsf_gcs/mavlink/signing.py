"""MAVLink 2 message signing for the GCS: key files, the signature check, outgoing stamps.

The signature (MAVLink guide, "Message signing") is the first 6 bytes of
SHA-256(secret_key + frame up to and including the 7-byte link id and timestamp); the
timestamp counts 10 us units since 2015-01-01 UTC, and must grow on every (link id, sysid,
compid) stream. We check it ourselves rather than through pymavlink's parser for three reasons:
one key per vehicle on a shared link (pymavlink holds one key per parser), the order of checks
(pymavlink records a stream's timestamp before it knows the signature is good, so one forged
frame with a far-future timestamp would make every later real frame look replayed), and
counters per vehicle of what was refused and why.

Key files (`nsf-gcs keygen` writes them) are TOML, never part of a mission file:

    default = "<64 hex digits>"      # every vehicle without a key of its own
    [vehicles]
    2 = "<64 hex digits>"            # by sysid

A key never appears in a log line, a repr or a results file.
"""

from __future__ import annotations

import enum
import hashlib
import os
import secrets
import stat
import struct
import time
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from nsf_gcs.mavlink.errors import MavlinkError

__all__ = ["ALLOWED_UNSIGNED", "SIGNING_EPOCH_UNIX_S", "KeyFileError", "SignatureCheck",
           "SigningKeys", "Verdict", "readable_by_others", "sign_with", "signing_timestamp",
           "write_key_file"]

SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z
#: Accepted unsigned even with a key (the signing guide's example, and PX4's list): a radio's
#: own status, which the radio cannot sign.
ALLOWED_UNSIGNED = frozenset({mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
#: A stream first heard with a timestamp more than this far behind our clock is a replay
#: (the guide's one minute, in 10 us units).
_NEW_STREAM_MAX_AGE = 60 * 100_000
_SIGNATURE_BLOCK = 13  # link id (1), timestamp (6), signature (6)
#: Streams (link id, sysid, compid) remembered per link, as the MAVLink C library's
#: MAVLINK_MAX_SIGNING_STREAMS: a new stream when full is refused (forgetting one would let
#: its recent frames be replayed).
MAX_STREAMS = 16
_IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_KEY_HEX_LEN = 64
_timestamp_of = struct.Struct("<Q").unpack


class KeyFileError(MavlinkError, ValueError):
    """A key file that cannot be used: the message names the file and what is wrong (never
    the key)."""


def signing_timestamp(unix_time: Callable[[], float] = time.time) -> int:
    """Now as a MAVLink signing timestamp (10 us units since 2015-01-01 UTC)."""
    return int((unix_time() - SIGNING_EPOCH_UNIX_S) * 100_000)


class SigningKeys:
    """Keys by sysid, with a default; its repr says how many, never what."""

    __slots__ = ("_by_sysid", "_default", "source")

    def __init__(self, default: bytes | None = None, by_sysid: Mapping[int, bytes] | None = None,
                 source: str = "keys") -> None:  # fmt: skip
        for key in (default, *(by_sysid or {}).values()):
            if key is not None and len(key) != 32:
                raise KeyFileError(f"{source}: a MAVLink 2 key is 32 bytes, got {len(key)}")
        self._default = default
        self._by_sysid = dict(by_sysid or {})
        self.source = source

    def __repr__(self) -> str:
        return (f"SigningKeys({self.source}: default {'set' if self._default else 'none'}, "
                f"{len(self._by_sysid)} per vehicle)")  # fmt: skip

    def key_for(self, sysid: int) -> bytes | None:
        return self._by_sysid.get(sysid, self._default)

    @property
    def default_key(self) -> bytes | None:
        return self._default

    @classmethod
    def generate(cls) -> SigningKeys:
        return cls(secrets.token_bytes(32), source="a new key")

    @classmethod
    def load(cls, path: str | Path) -> SigningKeys:
        """Read a key file; KeyFileError names the file and the entry that is wrong."""
        file = Path(path)
        try:
            data = tomllib.loads(file.read_text(encoding="utf-8"))
        except OSError as exc:
            raise KeyFileError(f"{file}: cannot read key file: {exc.strerror or exc}") from None
        except (UnicodeDecodeError, tomllib.TOMLDecodeError):
            # Not the parser's message: it may quote the line, and a key must not reach a log.
            raise KeyFileError(f"{file}: not a TOML key file") from None
        unknown = sorted(set(data) - {"default", "vehicles"})
        if unknown:
            raise KeyFileError(f"{file}: unknown entries {unknown}; allowed: default, vehicles")
        default = _key(data.get("default"), file, "default")
        vehicles = data.get("vehicles", {})
        if not isinstance(vehicles, dict):
            raise KeyFileError(f"{file}: [vehicles] must be a table of sysid = key")
        by_sysid: dict[int, bytes] = {}
        for name, value in vehicles.items():
            if not (name.isdigit() and 1 <= int(name) <= 254):
                raise KeyFileError(f"{file}: vehicles.{name}: a sysid is 1..254")
            key = _key(value, file, f"vehicles.{name}")
            assert key is not None
            by_sysid[int(name)] = key
        if default is None and not by_sysid:
            raise KeyFileError(f"{file}: no key in it (default = ... or [vehicles])")
        return cls(default, by_sysid, source=str(file))

    def hex_for(self, sysid: int) -> str | None:
        """The key of `sysid` as hex, for handing to the built-in emulator (never logged)."""
        key = self.key_for(sysid)
        return None if key is None else key.hex()


def _key(value: Any, file: Path, where: str) -> bytes | None:
    if value is None:
        return None
    if not (isinstance(value, str) and len(value) == _KEY_HEX_LEN and
            all(c in "0123456789abcdefABCDEF" for c in value)):  # fmt: skip
        raise KeyFileError(f"{file}: {where}: a key is 64 hexadecimal digits (32 bytes)")
    return bytes.fromhex(value)


def write_key_file(path: str | Path, keys: SigningKeys | None = None) -> SigningKeys:
    """Write a key file readable by its owner only (a new random default key unless `keys`);
    refuses to overwrite an existing file."""
    keys = keys or SigningKeys.generate()
    file = Path(path)
    default = keys.default_key
    if default is None:
        raise KeyFileError("write_key_file writes a default key; none given")
    text = ("# MAVLink 2 signing key (nsf-gcs keygen). Keep it secret: anyone with it can\n"
            "# command the vehicles that hold it. Per vehicle: [vehicles] <sysid> = \"<hex>\".\n"
            f'default = "{default.hex()}"\n')  # fmt: skip
    try:
        fd = os.open(file, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise KeyFileError(f"{file}: exists; not overwriting a key file") from None
    except OSError as exc:
        raise KeyFileError(f"{file}: cannot write: {exc.strerror or exc}") from None
    with os.fdopen(fd, "w", encoding="utf-8") as handle:
        handle.write(text)
    return SigningKeys(default, source=str(file))


def readable_by_others(path: str | Path) -> bool:
    """Whether group or others may read the key file (a warning, as ssh gives)."""
    return bool(Path(path).stat().st_mode & (stat.S_IRGRP | stat.S_IROTH))


class Verdict(enum.Enum):
    GOOD = "good"
    UNSIGNED = "unsigned"  # no signature, and not of the allowed unsigned messages
    ALLOWED_UNSIGNED = "allowed_unsigned"
    BAD_SIGNATURE = "bad_signature"
    REPLAYED = "replayed"  # a timestamp not newer than the stream's last, or a minute old
    UNVERIFIED = "unverified"  # signed, but we hold no key for the sender


class SignatureCheck:
    """Checks inbound frames against the keys; one per link (its streams' timestamps)."""

    __slots__ = ("_streams", "clock", "keys")

    def __init__(self, keys: SigningKeys, clock: Callable[[], int] = signing_timestamp) -> None:
        self.keys = keys
        self.clock = clock
        self._streams: dict[tuple[int, int, int], int] = {}

    def verdict(self, msg: Any) -> Verdict:
        header = msg.get_header()
        key = self.keys.key_for(header.srcSystem)
        signed = bool(header.incompat_flags & _IFLAG_SIGNED)
        if key is None:
            return Verdict.UNVERIFIED if signed else Verdict.GOOD
        if not signed:
            return Verdict.ALLOWED_UNSIGNED if header.msgId in ALLOWED_UNSIGNED \
                else Verdict.UNSIGNED  # fmt: skip
        buf = bytes(msg.get_msgbuf())
        if len(buf) < _SIGNATURE_BLOCK + 12:
            return Verdict.BAD_SIGNATURE
        if hashlib.sha256(key + buf[:-6]).digest()[:6] != buf[-6:]:
            return Verdict.BAD_SIGNATURE
        link_id = buf[-_SIGNATURE_BLOCK]
        timestamp = _timestamp_of(buf[-12:-6] + b"\x00\x00")[0]
        stream = (link_id, header.srcSystem, header.srcComponent)
        last = self._streams.get(stream)
        if last is None:
            if timestamp + _NEW_STREAM_MAX_AGE < self.clock() or \
                    len(self._streams) >= MAX_STREAMS:  # fmt: skip
                return Verdict.REPLAYED
        elif timestamp <= last:
            return Verdict.REPLAYED
        self._streams[stream] = timestamp  # only once the signature is known to be good
        return Verdict.GOOD


def sign_with(encoder: Any, key: bytes | None, link_id: int) -> None:
    """Make the pymavlink encoder sign its next frame with `key` (or not, for None); the
    timestamp never goes backwards and never falls behind the clock."""
    signing = encoder.signing
    if key is None:
        signing.sign_outgoing = False
        return
    signing.secret_key = key
    signing.link_id = link_id
    signing.sign_outgoing = True
    now = signing_timestamp()
    if signing.timestamp < now:
        signing.timestamp = now
