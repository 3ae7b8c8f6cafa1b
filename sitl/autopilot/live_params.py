"""Plain-float copies of the common parameters the control loop reads every step.

Reading a ParamTable by name costs a dict lookup per value per step; the autopilot instead
refreshes this object whenever the table's ``version`` changes, so a PARAM_SET takes effect
at the next step and the hot path reads attributes. A kind's own parameters are cached the
same way by its pilot (``Pilot.refresh_params``).
"""

from __future__ import annotations

from sitl.autopilot.params import ParamTable


class LiveParams:
    """The step-critical common parameters as floats (SI units); see
    :func:`~sitl.autopilot.params.common_param_specs`."""

    __slots__ = (
        "bat_crit_thr",
        "bat_low_thr",
        "disarm_land_s",
        "disarm_preflight_s",
        "dl_loss_s",
        "dll_action",
        "offboard_loss_s",
        "rc_loss_s",
        "version",
    )

    def __init__(self, table: ParamTable) -> None:
        self.version = -1
        self.refresh(table)

    def refresh(self, table: ParamTable) -> None:
        """Copy every value from ``table`` (cheap; only called when its version changed)."""
        g = table.get
        self.offboard_loss_s = g("COM_OF_LOSS_T")
        self.dl_loss_s = g("COM_DL_LOSS_T")
        self.dll_action = int(g("NAV_DLL_ACT"))
        self.rc_loss_s = g("COM_RC_LOSS_T")
        self.disarm_land_s = g("COM_DISARM_LAND")
        self.disarm_preflight_s = g("COM_DISARM_PRFLT")
        self.bat_low_thr = g("BAT_LOW_THR")
        self.bat_crit_thr = g("BAT_CRIT_THR")
        self.version = table.version
