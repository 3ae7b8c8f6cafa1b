"""A setpoint kind is named once per layer: the control loop's enum, the mission file's
`[runtime] setpoint` and the campaign's factor must agree (docs/architecture.md, "A setpoint
kind")."""

from typing import get_args

from nsf_gcs.campaign.factors import SETPOINTS
from nsf_gcs.mission.model import SetpointName
from nsf_gcs.runtime.control_loop import SetpointKind


def test_every_layer_knows_the_same_setpoint_kinds() -> None:
    assert {k.value for k in SetpointKind} == set(get_args(SetpointName)) == set(SETPOINTS)
