"""The display's latest errors (nsf_gcs.mission.runner.loop_setup.LatestErrors): computed on
read, they must be the floats the per-sample dict held (the same numpy reductions)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nsf_gcs.mission.runner.loop_setup import LatestErrors


def test_empty_before_the_first_sample() -> None:
    errors = LatestErrors()
    assert dict(errors) == {}
    assert math.isnan(errors.get("centroid_m", math.nan))  # what the status line shows
    with pytest.raises(KeyError):
        errors["shape_m"]


def test_values_of_the_latest_sample() -> None:
    errors = LatestErrors()
    rng = np.random.default_rng(3)
    errors.set(rng.normal(size=9), 1.0)
    e = rng.normal(size=9)
    errors.set(e, 2.5)  # only the latest counts
    assert dict(errors) == {
        "centroid_m": float(np.linalg.norm(e[0:3])),
        "shape_m": float(np.max(np.abs(e[3:5]))),
        "angles_deg": float(np.degrees(np.max(np.abs(e[5:9])))),
        "t_mission": 2.5,
    }
    with pytest.raises(KeyError):
        errors["nope"]
