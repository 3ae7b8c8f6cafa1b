"""Formation references: presets, expressions, z_F from the ground constraint and its checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nsf_gcs.formation.kinematics import Q_NAMES, forward
from nsf_gcs.formation.references import (
    PRESETS,
    FormationReference,
    ReferenceDefinitionError,
    VariableSpec,
)

H_TABLE23 = math.sqrt((16 + 16 - 32 / 2) / 2)  # median of the 4 m, 4 m, right-angle triangle
TIMES = np.linspace(0.0, 40.0, 81)


def _numeric_rate(ref: FormationReference, t: np.ndarray, h: float = 1e-5) -> np.ndarray:
    return (ref.q_ref(t + h) - ref.q_ref(t - h)) / (2 * h)


def test_table1_values_and_rates() -> None:
    ref = FormationReference.from_preset("table1")
    q = ref.q_ref(TIMES)
    assert q.shape == (81, 9)
    np.testing.assert_allclose(q[:, 0], 4 * TIMES / 15)
    np.testing.assert_allclose(q[:, 1], np.sin(TIMES / 15))
    np.testing.assert_allclose(q[:, 2], 2.0)
    np.testing.assert_allclose(q[:, 5], math.pi / 3)
    np.testing.assert_allclose(q[:, 7], -math.pi / 18)
    qd = ref.q_ref_dot(TIMES)
    np.testing.assert_allclose(qd[:, 0], 4 / 15)
    np.testing.assert_allclose(qd[:, 1], np.cos(TIMES / 15) / 15)
    np.testing.assert_allclose(qd[:, 2:], 0.0)
    assert ref.q_ref(3.0).shape == (9,)
    assert ref.q_ref_dot(3.0).shape == (9,)
    assert not ref.zf_from_constraint
    # The paper's note: all three drones between ~1.8 m and ~2.4 m.
    z = ref.positions(TIMES)[:, :, 2]
    assert z.min() == pytest.approx(1.825, abs=1e-3)
    assert z.max() == pytest.approx(2.351, abs=1e-3)


def test_table2_zf_from_r1_on_the_ground() -> None:
    ref = FormationReference.from_preset("table2")
    assert ref.ground == (True, False, False)
    assert ref.zf_from_constraint
    q = ref.q_ref(TIMES)
    expected = 2 * H_TABLE23 / 3 * math.sin(math.pi / 3)  # formation.md: z_F = (2 h_F/3) sin(theta)
    np.testing.assert_allclose(q[:, 2], expected, atol=1e-12)
    assert expected == pytest.approx(1.633, abs=1e-3)
    x = ref.positions(TIMES)
    np.testing.assert_allclose(x[:, 0, 2], 0.0, atol=1e-12)
    assert x[:, 1:, 2].min() > 2.3  # UAVs at ~2.59 m and ~2.31 m
    np.testing.assert_allclose(ref.q_ref_dot(TIMES)[:, 2], 0.0, atol=1e-8)
    ref.validate(40.0)


def test_table3_zf_from_r2_r3_on_the_ground() -> None:
    ref = FormationReference.from_preset("table3")
    q = ref.q_ref(TIMES)
    expected = -H_TABLE23 / 3 * math.sin(-math.pi / 3)
    np.testing.assert_allclose(q[:, 2], expected, atol=1e-12)
    assert expected == pytest.approx(0.816, abs=1e-3)
    x = ref.positions(TIMES)
    np.testing.assert_allclose(x[:, 1:, 2], 0.0, atol=1e-12)
    ref.validate(40.0)


def test_positions_round_trip_through_forward() -> None:
    for name in PRESETS:
        ref = FormationReference.from_preset(name)
        q = ref.q_ref(TIMES[:10])
        for k, x in enumerate(ref.positions(TIMES[:10])):
            np.testing.assert_allclose(forward(x), q[k], atol=1e-9)


def test_time_varying_zf_derivative_matches_finite_differences() -> None:
    # Shape and attitude change with time, so z_F(t) of a ground robot formation varies.
    ref = FormationReference.from_preset(
        "table2",
        {"thetaF": "pi/3 + 0.2*sin(t)", "pF": "4 + 0.5*sin(2*t)", "betaF": "pi/2 + 0.1*cos(t)"},
    )
    t = np.random.default_rng(7).uniform(0.0, 40.0, 50)
    zf = ref.q_ref(t)[:, 2]
    assert np.ptp(zf) > 0.3
    np.testing.assert_allclose(ref.q_ref_dot(t), _numeric_rate(ref, t), atol=1e-7)
    np.testing.assert_allclose(ref.positions(t)[:, 0, 2], 0.0, atol=1e-12)
    ref.validate(40.0)


def test_two_ground_robots_with_time_varying_pitch() -> None:
    ref = FormationReference.from_preset("table3", {"thetaF": "-pi/3 + 0.3*sin(0.5*t)"})
    t = np.random.default_rng(8).uniform(0.0, 40.0, 50)
    np.testing.assert_allclose(ref.q_ref_dot(t), _numeric_rate(ref, t), atol=1e-7)
    ref.validate(40.0)


def test_robot_velocities_match_finite_differences() -> None:
    ref = FormationReference.from_preset("table2", {"psiF": "pi/16 + 0.1*t"})
    t = np.array([0.5, 7.0, 21.3])
    x, v = ref.positions_and_velocities(t)
    h = 1e-5
    numeric = (ref.positions(t + h) - ref.positions(t - h)) / (2 * h)
    np.testing.assert_allclose(v, numeric, atol=1e-7)
    np.testing.assert_allclose(x, ref.positions(t))
    x0, v0 = ref.positions_and_velocities(0.5)
    assert x0.shape == (3, 3)
    assert v0.shape == (3, 3)


def test_printed_table2_puts_the_centroid_below_ground() -> None:
    ref = FormationReference.from_preset("table2", {"thetaF": "-pi/3"})
    assert ref.q_ref(0.0)[2] == pytest.approx(-1.633, abs=1e-3)


def test_explicit_zf_contradicting_the_ground_is_refused() -> None:
    ref = FormationReference.from_preset("table2", {"zF": 1.3})  # the printed "~1.3 m"
    assert not ref.zf_from_constraint
    with pytest.raises(ReferenceDefinitionError) as info:
        ref.validate(40.0)
    message = str(info.value)
    assert "ground robot R1" in message
    assert "t = 0.000 s" in message
    assert "zF = 1.3" in message


def test_explicit_zf_that_contradicts_only_later_names_that_time() -> None:
    zf = 2 * H_TABLE23 / 3 * math.sin(math.pi / 3)
    ref = FormationReference.from_preset(
        "table2", {"zF": f"{zf!r} + max(0, t - 12)"}, robot_names=("ugv1", "uav1", "uav2")
    )
    with pytest.raises(ReferenceDefinitionError, match=r"R1 \(ugv1\) would be at z = 0\.0100 m"):
        ref.validate(40.0, step_s=0.01)
    with pytest.raises(ReferenceDefinitionError, match=r"t = 12\.0[0-9]0 s"):
        ref.validate(40.0, step_s=0.01)


def test_explicit_consistent_zf_is_accepted() -> None:
    zf = f"2*{H_TABLE23!r}/3*sin(pi/3)"
    FormationReference.from_preset("table2", {"zF": zf}).validate(40.0)


def test_two_ground_robots_need_zero_roll() -> None:
    ref = FormationReference.from_preset("table3", {"phiF": "pi/32"})
    with pytest.raises(ReferenceDefinitionError) as info:
        ref.validate(40.0)
    message = str(info.value)
    assert "ground robot R2" in message
    assert "t = 0.000 s" in message
    assert "cannot keep both ground robots" in message


def test_roll_that_starts_later_is_reported_at_its_first_time() -> None:
    ref = FormationReference.from_preset("table3", {"phiF": "0.2*max(0, t - 20)"})
    with pytest.raises(ReferenceDefinitionError, match=r"t = 20\.0[0-9]0 s"):
        ref.validate(40.0)


def test_user_variables_and_errors() -> None:
    variables: dict[str, VariableSpec] = {n: 0.0 for n in Q_NAMES}
    variables |= {"pF": 3, "qF": "3", "betaF": "pi/3", "zF": "1+t/10"}
    ref = FormationReference(variables)
    assert ref.q_ref_dot(1.0)[2] == pytest.approx(0.1)
    with pytest.raises(ReferenceDefinitionError, match=r"missing variable.*zF.*on the ground"):
        FormationReference({k: v for k, v in variables.items() if k != "zF"})
    with pytest.raises(ReferenceDefinitionError, match=r"unknown reference variable.*wF"):
        FormationReference(variables | {"wF": 1})
    with pytest.raises(ReferenceDefinitionError, match=r"variable thetaF.*unknown name 'theta'"):
        FormationReference(variables | {"thetaF": "theta"})
    with pytest.raises(ReferenceDefinitionError, match="at least one robot must be aerial"):
        FormationReference(variables, ground=(True, True, True))
    with pytest.raises(ReferenceDefinitionError, match="unknown preset 'table9'"):
        FormationReference.from_preset("table9")


def test_values_outside_the_domain_name_variable_and_time() -> None:
    variables: dict[str, VariableSpec] = {n: 0.0 for n in Q_NAMES}
    variables |= {"pF": "3 - t/5", "qF": 3, "betaF": 1, "zF": 2}
    ref = FormationReference(variables)
    ref.q_ref(10.0)
    with pytest.raises(ReferenceDefinitionError, match=r"pF = -0\.2 at t = 16\.000 s.*> 0 m"):
        ref.q_ref(np.array([0.0, 16.0]))
    broken = FormationReference(variables | {"psiF": "log(10 - t)"})
    with pytest.raises(ReferenceDefinitionError, match=r"psiF = 'log\(10 - t\)'.*t = 11\.000 s"):
        broken.q_ref(np.array([1.0, 11.0]))
    with pytest.raises(ReferenceDefinitionError, match=r"thetaF"):
        FormationReference(variables | {"thetaF": "pi/2"}).q_ref(0.0)
