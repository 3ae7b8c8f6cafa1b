"""The onboard parameter table: PX4-named parameters with types, ranges and index order.

MAVLink's parameter protocol addresses a parameter by name (<= 16 chars) or by index
(0..count-1) and carries every value as a float plus a MAV_PARAM_TYPE. The table keeps the
index order fixed for the life of the vehicle (QGroundControl caches by index and count).
Values are plain floats; INT32 parameters hold integral floats. The autopilot reads them through
:meth:`ParamTable.get` and watches :attr:`ParamTable.version` to refresh its cached copies,
so a set takes effect at the next step.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

from sitl.errors import SitlError

MAX_PARAM_NAME_LEN = 16


class ParamType(enum.IntEnum):
    """MAV_PARAM_TYPE values of the two types we use."""

    INT32 = 6
    REAL32 = 9


class ParamError(SitlError, ValueError):
    """A parameter get/set that cannot be honoured; the message names the parameter and why."""


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter: PX4 name, type, default, inclusive range, unit, meaning.

    ``allowed`` restricts an INT32 parameter to an enumeration (e.g. an action code).
    ``read_only`` parameters can be given at construction (overrides) but not set later.
    """

    name: str
    type: ParamType
    default: float
    min: float
    max: float
    unit: str
    description: str
    read_only: bool = False
    allowed: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if not self.name or len(self.name) > MAX_PARAM_NAME_LEN or not self.name.isascii():
            raise ValueError(f"parameter name {self.name!r} must be 1..16 ASCII characters")
        if not self.min <= self.max:
            raise ValueError(f"parameter {self.name}: min {self.min} > max {self.max}")
        self.validate(self.default)

    def range_text(self) -> str:
        if self.allowed is not None:
            return "one of " + ", ".join(str(v) for v in self.allowed)
        if self.type is ParamType.INT32:
            return f"an integer in [{int(self.min)}, {int(self.max)}]"
        return f"[{self.min:g}, {self.max:g}]"

    def validate(self, value: float) -> float:
        """The value as stored (a float), or ParamError naming the parameter and its range."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParamError(f"{self.name}: {value!r} is not a number") from None
        if not math.isfinite(v):
            raise ParamError(f"{self.name}: {value!r} is not finite; allowed {self.range_text()}")
        if self.type is ParamType.INT32 and v != math.floor(v):
            raise ParamError(f"{self.name}: {v:g} is not an integer; allowed {self.range_text()}")
        if self.allowed is not None and int(v) not in self.allowed:
            raise ParamError(f"{self.name}: {v:g} out of range; allowed {self.range_text()}")
        if not self.min <= v <= self.max:
            unit = f" {self.unit}" if self.unit else ""
            raise ParamError(
                f"{self.name}: {v:g}{unit} out of range; allowed {self.range_text()}{unit}"
            )
        return v


@dataclass(frozen=True, slots=True)
class ParamEntry:
    """A parameter as the protocol reports it (PARAM_VALUE fields)."""

    name: str
    value: float
    type: ParamType
    index: int
    count: int


class ParamTable:
    """Named, typed, range-checked parameters in a fixed index order.

    ``overrides`` replace defaults at construction (read-only ones included: that is how the
    endpoint sets SYSID_THISMAV); an unknown name or a bad value raises ParamError.
    """

    __slots__ = ("_index", "_specs", "_values", "version")

    def __init__(self, specs: Sequence[ParamSpec], overrides: Mapping[str, float] | None = None):
        self._specs: tuple[ParamSpec, ...] = tuple(specs)
        self._index: dict[str, int] = {}
        for i, spec in enumerate(self._specs):
            if spec.name in self._index:
                raise ValueError(f"duplicate parameter {spec.name}")
            self._index[spec.name] = i
        self._values: list[float] = [s.default for s in self._specs]
        self.version = 0  # bumped on every successful set; lets readers cache values
        for name, value in (overrides or {}).items():
            i = self._lookup(name)
            self._values[i] = self._specs[i].validate(value)

    def _lookup(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    @property
    def count(self) -> int:
        return len(self._specs)

    def __len__(self) -> int:
        return len(self._specs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self._specs)

    def spec(self, name: str) -> ParamSpec:
        return self._specs[self._lookup(name)]

    def index_of(self, name: str) -> int:
        return self._lookup(name)

    def get(self, name: str) -> float:
        return self._values[self._lookup(name)]

    def entry(self, name: str) -> ParamEntry:
        return self.entry_at(self._lookup(name))

    def entry_at(self, index: int) -> ParamEntry:
        """The entry at ``index`` (0..count-1); ParamError otherwise."""
        if not 0 <= index < len(self._specs):
            raise ParamError(f"parameter index {index} out of range 0..{len(self._specs) - 1}")
        s = self._specs[index]
        return ParamEntry(s.name, self._values[index], s.type, index, len(self._specs))

    def set(self, name: str, value: float) -> ParamEntry:
        """Set by name after validation; returns the stored entry (for PARAM_VALUE)."""
        i = self._lookup(name)
        spec = self._specs[i]
        if spec.read_only:
            raise ParamError(f"{name} is read-only")
        self._values[i] = spec.validate(value)
        self.version += 1
        return self.entry_at(i)

    def set_at(self, index: int, value: float) -> ParamEntry:
        return self.set(self.entry_at(index).name, value)

    def __iter__(self) -> Iterator[ParamEntry]:
        for i in range(len(self._specs)):
            yield self.entry_at(i)


_R = ParamType.REAL32
_I = ParamType.INT32

# Data-link-loss actions implemented (PX4 NAV_DLL_ACT codes).
DLL_ACT_DISABLED = 0
DLL_ACT_HOLD = 1
DLL_ACT_LAND = 3


def common_param_specs(mav_type: int) -> list[ParamSpec]:
    """The parameters every vehicle kind has, in index order: identity, failsafe timeouts and
    actions, battery thresholds, auto-disarm delays. A kind appends its own (its plug-in's
    ``param_specs``); ``mav_type`` is the kind's MAV_TYPE."""
    return [
        ParamSpec("SYSID_THISMAV", _I, 1, 1, 250, "", "MAVLink system id", read_only=True),
        ParamSpec("MAV_TYPE", _I, mav_type, 0, 255, "", "MAV_TYPE (2 quad, 10 rover)",
                  read_only=True),
        ParamSpec("COM_OF_LOSS_T", _R, 1.0, 0.0, 60.0, "s",
                  "offboard setpoint age after which the vehicle holds"),
        ParamSpec("COM_DL_LOSS_T", _I, 10, 5, 300, "s",
                  "GCS heartbeat silence that triggers NAV_DLL_ACT"),
        ParamSpec("NAV_DLL_ACT", _I, DLL_ACT_LAND, 0, 3, "",
                  "GCS link loss action: 0 none, 1 hold, 3 land (rover: stop)",
                  allowed=(DLL_ACT_DISABLED, DLL_ACT_HOLD, DLL_ACT_LAND)),
        ParamSpec("COM_RC_LOSS_T", _R, 0.5, 0.0, 35.0, "s",
                  "MANUAL_CONTROL silence after which MANUAL falls back to hold"),
        ParamSpec("COM_DISARM_LAND", _R, 2.0, -1.0, 20.0, "s",
                  "auto-disarm delay after landing (<= 0 disables)"),
        ParamSpec("COM_DISARM_PRFLT", _R, 10.0, -1.0, 60.0, "s",
                  "auto-disarm delay when armed but never taken off (<= 0 disables)"),
        ParamSpec("BAT_LOW_THR", _R, 0.15, 0.12, 0.5, "",
                  "battery fraction: warning, and arming refused below it"),
        ParamSpec("BAT_CRIT_THR", _R, 0.07, 0.05, 0.5, "",
                  "battery fraction that triggers land (rover: stop)"),
    ]
