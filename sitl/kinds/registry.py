"""The one place that lists the emulator's vehicle kinds; everything else asks it.

A new kind is a package under sitl/kinds/ exporting ``PLUGIN`` (a KindPlugin), and one line
in :data:`KINDS`. Its profiles become loadable by name (sitl.profiles), usable in vehicle sets
(``kind`` = the plug-in's vehicle class, ``profile`` = one of its profiles) and in
``--vehicles``, and listed to nsf_gcs's launcher (sitl.profiles.PROFILE_KINDS).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sitl.autopilot.params import ParamSpec, common_param_specs
from sitl.autopilot.px4_params import ground_station_param_specs, navigation_param_specs
from sitl.errors import SitlError
from sitl.kinds import ackermann, quad, rover
from sitl.kinds.plugin import KindPlugin, VehicleClass

#: Every kind, in this order; the first kind of a vehicle class gives the class's default
#: profile (a vehicle-set entry with ``kind = "rover"`` and no profile is a pioneer3dx).
KINDS: tuple[KindPlugin, ...] = (
    quad.PLUGIN,
    rover.PLUGIN,
    ackermann.PLUGIN,
)

_BY_NAME: Mapping[str, KindPlugin] = {k.name: k for k in KINDS}
_BY_PROFILE: Mapping[str, KindPlugin] = {p: k for k in KINDS for p in k.profiles}


class KindError(SitlError, ValueError):
    """An emulator vehicle kind that does not exist, or params that are not that kind's."""


def kind_plugin(name: str) -> KindPlugin:
    try:
        return _BY_NAME[name]
    except (KeyError, TypeError):
        raise KindError(
            f"vehicle kind must be one of {', '.join(repr(n) for n in _BY_NAME)}, got {name!r}"
        ) from None


def profile_names() -> tuple[str, ...]:
    """Every named profile of every kind, in registry order."""
    return tuple(_BY_PROFILE)


def kind_of_profile(profile: str) -> KindPlugin | None:
    """The kind a named profile belongs to, or None for an unknown name."""
    return _BY_PROFILE.get(profile)


def profiles_of_class(vehicle_class: str) -> list[str]:
    """The profiles a vehicle of this class (``quad``, ``rover``) may name, sorted."""
    return sorted(p for p, k in _BY_PROFILE.items() if k.vehicle_class == vehicle_class)


def vehicle_classes() -> tuple[VehicleClass, ...]:
    return tuple(dict.fromkeys(k.vehicle_class for k in KINDS))


def default_profile(vehicle_class: str) -> str:
    """The profile of a vehicle of this class that names none."""
    for k in KINDS:
        if k.vehicle_class == vehicle_class:
            return k.default_profile
    raise KindError(f"vehicle class must be one of {', '.join(vehicle_classes())}, "
                    f"got {vehicle_class!r}")


def vehicle_param_specs(kind: str | KindPlugin, params: Any = None) -> list[ParamSpec]:
    """The whole parameter table of a vehicle of ``kind`` in index order: the common
    parameters, the kind's own with defaults from ``params`` (its profile; None: the kind's
    default profile), the navigator's, then those ground stations read at connect."""
    plugin = kind if isinstance(kind, KindPlugin) else kind_plugin(kind)
    if params is None:
        params = plugin.params_type(**plugin.profiles[plugin.default_profile])
    return (common_param_specs(plugin.mav_type) + plugin.param_specs(params)
            + navigation_param_specs(plugin.flies) + ground_station_param_specs(plugin.flies))
