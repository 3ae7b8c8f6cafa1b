"""The AR.Drone 2.0-like quadrotor: plant (plant.py), onboard position/velocity controller
(control.py), setpoint shaping and stick mapping (guidance.py), the pilot below the mode
machine (pilot.py), its profile (profile.py) and its PX4 parameters (params.py)."""

from sitl.autopilot.modes import ALL_MODES
from sitl.kinds.plugin import KindPlugin
from sitl.kinds.quad.params import quad_param_specs
from sitl.kinds.quad.pilot import QuadPilot
from sitl.kinds.quad.profile import PROFILES, QuadParams

PLUGIN: KindPlugin = KindPlugin(
    name="quad",
    vehicle_class="quad",
    mav_type=2,  # MAV_TYPE_QUADROTOR
    noun="quad",
    flies=True,
    supported_modes=ALL_MODES,
    params_type=QuadParams,
    profiles=PROFILES,
    make_pilot=QuadPilot,
    param_specs=quad_param_specs,
)
