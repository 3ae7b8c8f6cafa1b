"""Vehicle-set configuration: TOML files in configs/vehicles/set_*.toml or a `--vehicles` spec.

Validated with pydantic (`extra="forbid"`), so a typo in a field name is an error, and every
error is turned into a `VehicleSetError` whose message names the file, the field and what is
allowed. Units are in the field names. Positions are world ENU metres (x east, y north, z up)
relative to the set's origin (`origin.lat_deg/lon_deg/alt_m`, the point published as the
LOCAL_POSITION_NED origin; each vehicle's home is where it starts).

A vehicle's `kind` is what a ground station sees (`quad` or `rover`); its `profile` picks the
emulator's vehicle kind (sitl.kinds.registry): every kind's profiles belong to one of those
two, so a new kind of ground vehicle is a `kind = "rover"` with one of its profiles.

A vehicle may change parameters of its profile with ``profile_overrides`` (keys of
`sitl.profiles`, e.g. ``profile_overrides = { wind_east_m_s = 1.5, position_noise_std_m =
0.02 }``), checked against the profile's keys and ranges like a profile file.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from sitl.errors import SitlError
from sitl.faults import LinkFaultSpec, VehicleFaultSpec
from sitl.kinds.plugin import KindPlugin, VehicleClass
from sitl.kinds.registry import (
    default_profile,
    kind_of_profile,
    profiles_of_class,
    vehicle_classes,
)
from sitl.profiles import ProfileError, load_profile

Rate = Annotated[float, Field(ge=0.0, le=1.0)]
SimSeconds = Annotated[float, Field(ge=0.0, le=60.0)]
Port = Annotated[int, Field(ge=1024, le=65535)]
RateHz = Annotated[float, Field(ge=0.0, le=1000.0)]


class VehicleSetError(SitlError, ValueError):
    """A vehicle-set configuration is invalid; the message says where and why."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class LinkFaultsModel(_Strict):
    """Faults of one link direction (see sitl.faults)."""

    loss_rate: Rate = 0.0
    latency_s: SimSeconds = 0.0
    jitter_s: SimSeconds = 0.0
    duplicate_rate: Rate = 0.0
    reorder_rate: Rate = 0.0
    reorder_delay_s: SimSeconds = 0.05
    outages_s: list[tuple[float, float]] = Field(default_factory=list)

    @field_validator("outages_s")
    @classmethod
    def _windows_ordered(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for start, end in v:
            if not 0.0 <= start < end:
                raise ValueError(
                    f"each outage [start_s, end_s] needs 0 <= start < end, got {[start, end]}"
                )
        return v

    def to_spec(self) -> LinkFaultSpec:
        return LinkFaultSpec(
            loss_rate=self.loss_rate,
            latency_s=self.latency_s,
            jitter_s=self.jitter_s,
            duplicate_rate=self.duplicate_rate,
            reorder_rate=self.reorder_rate,
            reorder_delay_s=self.reorder_delay_s,
            outages_s=tuple((float(a), float(b)) for a, b in self.outages_s),
        )


class FaultsModel(_Strict):
    """Per-vehicle faults: `uplink` (GCS -> vehicle), `downlink` (vehicle -> GCS), death time,
    windows of a failed estimator (NaN positions)."""

    uplink: LinkFaultsModel = Field(default_factory=LinkFaultsModel)
    downlink: LinkFaultsModel = Field(default_factory=LinkFaultsModel)
    death_time_s: Annotated[float, Field(ge=0.0)] | None = None
    nan_position_s: list[tuple[float, float]] = Field(default_factory=list)

    @field_validator("nan_position_s")
    @classmethod
    def _nan_windows_ordered(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for start, end in v:
            if not 0.0 <= start < end:
                raise ValueError(f"window ({start}, {end}) must have 0 <= start < end")
        return v

    def to_spec(self) -> VehicleFaultSpec:
        return VehicleFaultSpec(
            uplink=self.uplink.to_spec(),
            downlink=self.downlink.to_spec(),
            death_time_s=self.death_time_s,
            nan_position_s=tuple((float(a), float(b)) for a, b in self.nan_position_s),
        )


class VehicleModel(_Strict):
    """One vehicle of a set."""

    kind: VehicleClass
    profile: str | None = None
    position_enu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: Annotated[float, Field(ge=-7.0, le=7.0)] = 0.0
    faults: FaultsModel = Field(default_factory=FaultsModel)
    signing_key_hex: str | None = None
    params: dict[str, float] = Field(default_factory=dict)
    # Profile parameters that differ from the named profile: one set can give each vehicle its
    # own wind or sensor noise without a profile file per variant.
    profile_overrides: dict[str, float] = Field(default_factory=dict)

    @field_validator("signing_key_hex")
    @classmethod
    def _key_is_32_bytes_hex(cls, v: str | None) -> str | None:
        if v is not None and not re.fullmatch(r"[0-9a-fA-F]{64}", v):
            raise ValueError("must be 64 hexadecimal characters (a 32-byte MAVLink 2 key)")
        return v

    @model_validator(mode="after")
    def _profile_matches_kind(self) -> VehicleModel:
        if self.profile is not None:
            owner = kind_of_profile(self.profile)
            allowed = profiles_of_class(self.kind)
            if owner is None:
                raise ValueError(f"unknown profile {self.profile!r}; allowed: {allowed}")
            if owner.vehicle_class != self.kind:
                raise ValueError(f"profile {self.profile!r} is not a {self.kind}; "
                                 f"allowed: {allowed}")
        try:
            self.profile_params()
        except ProfileError as exc:
            raise ValueError(f"profile_overrides: {exc}") from None
        return self

    def profile_params(self) -> Any:
        """The vehicle's profile with its `profile_overrides` applied (its kind's params)."""
        return load_profile(self.profile_name, self.profile_overrides)

    @property
    def profile_name(self) -> str:
        return self.profile if self.profile is not None else default_profile(self.kind)

    @property
    def plugin(self) -> KindPlugin:
        """The emulator's vehicle kind: the one its profile belongs to."""
        owner = kind_of_profile(self.profile_name)
        assert owner is not None  # checked at validation
        return owner

    @property
    def signing_key(self) -> bytes | None:
        return bytes.fromhex(self.signing_key_hex) if self.signing_key_hex else None


class OriginModel(_Strict):
    """Geodetic origin of the local ENU frame (WGS-84 degrees, metres AMSL)."""

    lat_deg: Annotated[float, Field(ge=-89.0, le=89.0)] = 47.397742
    lon_deg: Annotated[float, Field(ge=-180.0, le=180.0)] = 8.545594
    alt_m: Annotated[float, Field(ge=-500.0, le=9000.0)] = 488.0


class TelemetryRatesModel(_Strict):
    """Default stream rates in Hz of sim time (0 disables); SET_MESSAGE_INTERVAL overrides."""

    heartbeat_hz: RateHz = 1.0
    attitude_hz: RateHz = 50.0
    local_position_hz: RateHz = 50.0
    global_position_hz: RateHz = 50.0
    gps_raw_hz: RateHz = 5.0
    sys_status_hz: RateHz = 2.0
    extended_sys_state_hz: RateHz = 5.0
    battery_hz: RateHz = 1.0
    system_time_hz: RateHz = 1.0
    home_position_hz: RateHz = 0.5


class VehicleSetConfig(_Strict):
    """A set of vehicles run by one emulator process. Vehicle i is sysid i+1, compid 1, bound
    to `base_bind_port + i` and sending to `base_remote_port + i` on `host`."""

    vehicles: Annotated[list[VehicleModel], Field(min_length=1, max_length=250)]
    origin: OriginModel = Field(default_factory=OriginModel)
    telemetry: TelemetryRatesModel = Field(default_factory=TelemetryRatesModel)
    base_bind_port: Port = 14580
    base_remote_port: Port = 14540
    host: Literal["127.0.0.1"] = "127.0.0.1"
    physics_dt_s: Annotated[float, Field(gt=0.0, le=0.005)] = 0.005

    @model_validator(mode="after")
    def _ports_fit(self) -> VehicleSetConfig:
        n = len(self.vehicles)
        for name, base in (("base_bind_port", self.base_bind_port),
                           ("base_remote_port", self.base_remote_port)):
            if base + n - 1 > 65535:
                raise ValueError(f"{name} {base} + {n} vehicles exceeds port 65535")
        bind = set(range(self.base_bind_port, self.base_bind_port + n))
        remote = set(range(self.base_remote_port, self.base_remote_port + n))
        if bind & remote:
            raise ValueError("bind ports and remote ports overlap; move one base port")
        return self


def _format_errors(source: str, err: ValidationError) -> str:
    lines = [f"{source}: invalid vehicle set"]
    for e in err.errors():
        where = ".".join(str(p) for p in e["loc"]) or "(top level)"
        lines.append(f"  {where}: {e['msg']}")
    return "\n".join(lines)


def validate_vehicle_set(data: object, source: str = "<config>") -> VehicleSetConfig:
    """Validate already-parsed data; raises VehicleSetError naming `source` and the fields."""
    try:
        return VehicleSetConfig.model_validate(data)
    except ValidationError as err:
        raise VehicleSetError(_format_errors(source, err)) from None


def load_vehicle_set(path: str | Path) -> VehicleSetConfig:
    """Load and validate a vehicle-set TOML file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise VehicleSetError(f"{p}: cannot read vehicle set ({err.strerror or err})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise VehicleSetError(f"{p}: not valid TOML ({err})") from None
    return validate_vehicle_set(data, str(p))


def parse_vehicles_spec(spec: str, *, spacing_m: float = 3.0) -> list[dict[str, object]]:
    """Turn `quad,quad:ardrone2,rover:fast_rover` into vehicle dicts, placed `spacing_m` apart
    along east. Raises VehicleSetError naming the bad item and the allowed kinds/profiles."""
    items = [s.strip() for s in spec.split(",")]
    if not spec.strip() or any(not s for s in items):
        raise VehicleSetError(
            f"--vehicles {spec!r}: expected a comma-separated list like quad,rover")
    out: list[dict[str, object]] = []
    for i, item in enumerate(items):
        kind, _, profile = item.partition(":")
        if kind not in vehicle_classes():
            raise VehicleSetError(
                f"--vehicles item {i} {item!r}: kind must be one of {sorted(vehicle_classes())}"
            )
        vehicle: dict[str, object] = {"kind": kind, "position_enu_m": (spacing_m * i, 0.0, 0.0)}
        if profile:
            owner = kind_of_profile(profile)
            if owner is None or owner.vehicle_class != kind:
                allowed = profiles_of_class(kind)
                raise VehicleSetError(
                    f"--vehicles item {i} {item!r}: profile for {kind} must be one of {allowed}"
                )
            vehicle["profile"] = profile
        out.append(vehicle)
    return out
