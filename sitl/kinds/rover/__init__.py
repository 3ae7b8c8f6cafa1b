"""The Pioneer-like differential-drive rover: unicycle plant reporting a control point ahead of
the axle (plant.py), its kinematic tracking law (control.py), stick mapping and drive limit
(drive.py), the pilot below the mode machine (pilot.py), its profiles (profile.py:
``pioneer3dx``, ``fast_rover``) and its PX4 parameters (params.py)."""

from sitl.autopilot.modes import GROUND_MODES
from sitl.kinds.plugin import KindPlugin
from sitl.kinds.rover.params import rover_param_specs
from sitl.kinds.rover.pilot import RoverPilot
from sitl.kinds.rover.profile import PROFILES, RoverParams

PLUGIN: KindPlugin = KindPlugin(
    name="rover",
    vehicle_class="rover",
    mav_type=10,  # MAV_TYPE_GROUND_ROVER
    noun="rover",
    flies=False,
    supported_modes=GROUND_MODES,
    params_type=RoverParams,
    profiles=PROFILES,
    make_pilot=RoverPilot,
    param_specs=rover_param_specs,
)
