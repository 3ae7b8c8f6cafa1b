"""The Ackermann (car-like, front-steered) rover, as PX4's rover-Ackermann airframes: a
kinematic bicycle plant with steering lock and rate limits (plant.py), its OFFBOARD speed and
steering law (control.py), the pilot below the mode machine (pilot.py), its profile
(profile.py: ``ackermann``) and its RA_* parameters (params.py). A "rover" to a ground
station (MAV_TYPE_GROUND_ROVER); unlike the differential-drive rover it cannot turn on the
spot."""

from sitl.autopilot.modes import GROUND_MODES
from sitl.kinds.ackermann.params import ackermann_param_specs
from sitl.kinds.ackermann.pilot import AckermannPilot
from sitl.kinds.ackermann.profile import PROFILES, AckermannParams
from sitl.kinds.plugin import KindPlugin

PLUGIN: KindPlugin = KindPlugin(
    name="ackermann",
    vehicle_class="rover",
    mav_type=10,  # MAV_TYPE_GROUND_ROVER
    noun="rover",
    flies=False,
    supported_modes=GROUND_MODES,
    params_type=AckermannParams,
    profiles=PROFILES,
    make_pilot=AckermannPilot,
    param_specs=ackermann_param_specs,
)
