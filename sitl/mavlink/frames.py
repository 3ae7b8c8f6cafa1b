"""Frame conversions between the emulator's world ENU and MAVLink's NED / geodetic frames.

World ENU: x east, y north, z up (metres); yaw 0 = east, counter-clockwise positive.
LOCAL_NED: x north, y east, z down; yaw 0 = north, clockwise positive.
Geodetic positions use a flat-earth (local tangent plane) approximation around the set's
origin, which is exact enough for the few hundred metres a formation covers.
"""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6_378_137.0

Vec3 = tuple[float, float, float]


def enu_to_ned(v: Vec3) -> Vec3:
    """(east, north, up) -> (north, east, down); works for positions, velocities, accelerations."""
    return (v[1], v[0], -v[2])


def ned_to_enu(v: Vec3) -> Vec3:
    """(north, east, down) -> (east, north, up)."""
    return (v[1], v[0], -v[2])


def wrap_pi(angle_rad: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    """ENU yaw (0 east, CCW) -> NED yaw (0 north, CW), wrapped to [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_enu_rad)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """NED yaw (0 north, CW) -> ENU yaw (0 east, CCW), wrapped to [-pi, pi)."""
    return wrap_pi(math.pi / 2.0 - yaw_ned_rad)


def enu_to_geodetic(
    position_enu_m: Vec3, origin_lat_deg: float, origin_lon_deg: float, origin_alt_m: float
) -> tuple[float, float, float]:
    """World ENU position (m) -> (lat deg, lon deg, alt m AMSL) around the origin."""
    east, north, up = position_enu_m
    lat = origin_lat_deg + math.degrees(north / EARTH_RADIUS_M)
    lon = origin_lon_deg + math.degrees(
        east / (EARTH_RADIUS_M * math.cos(math.radians(origin_lat_deg)))
    )
    return lat, lon, origin_alt_m + up


def ned_offset_from_body(forward: float, right: float, down: float, yaw_ned_rad: float) -> Vec3:
    """A yaw-aligned body vector (forward, right, down) rotated into NED by the current yaw."""
    c, s = math.cos(yaw_ned_rad), math.sin(yaw_ned_rad)
    return (c * forward - s * right, s * forward + c * right, down)
