"""The robot registry (models/robots/registry.py): one entry per robot, everything a scenario needs of it.

Oracles: the sizes and nominal configurations written by hand below (the paper's arm, the
vendors' joint counts), the built models' own joints, and a run of a registered copy of the
2-DOF arm that must equal the built-in one bit for bit (the entry is all a robot needs)."""

import dataclasses
import functools

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from safl.analysis.runs.simulation import simulate
from safl.models.robots.model import ArmModel, PlanarArmModel, RobotSpec
from safl.models.robots.planar import add_planar_arm
from safl.models.robots.registry import (
    add_robot,
    get_robot,
    make_robot_plant,
    register_robot,
    robot_names,
    robot_sizes,
    unregister_robot,
)
from safl.models.scenarios.io import load_scenario, validate_scenario

#: name -> (n, m, q0) written from the model descriptions (models/robots/registry.py, models/robots/arms.py docstrings)
EXPECTED = {
    "2dof": (2, 2, (0.0, np.pi / 2)),
    "3dof": (3, 2, (0.0, 0.0, np.pi / 2)),
    "panda": (7, 3, (0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4)),
    "ur5": (6, 3, (0.0, -1.2, 1.6, -1.97, -np.pi / 2, 0.0)),
    "ur5-wrist-locked": (3, 3, (0.0, -1.2, 1.6)),
}


@pytest.fixture
def user_robot():
    """Registers entries for one test and removes them afterwards."""
    names = []

    def register(spec, **kw):
        register_robot(spec, **kw)
        names.append(spec.name)
        return spec

    yield register
    for name in names:
        if name in robot_names():
            unregister_robot(name)


@pytest.mark.parametrize("name", list(EXPECTED))
def test_every_builtin_robot_is_one_entry_whose_model_matches_it(name):
    n, m, q0 = EXPECTED[name]
    spec = get_robot(name)
    assert (spec.num_joints, spec.num_task, robot_sizes(name)) == (n, m, (n, m))
    np.testing.assert_allclose(spec.q0, q0, rtol=0, atol=1e-15)
    assert spec.description and spec.name == name
    plant, arm = make_robot_plant(name)
    assert isinstance(arm, ArmModel) and arm.variant == name
    assert (arm.num_joints, arm.num_task, len(arm.task_axes)) == (n, m, m)
    np.testing.assert_array_equal(arm.q0, np.asarray(spec.q0, float))
    lower = [j.position_lower_limits()[0] for j in arm.joints]
    upper = [j.position_upper_limits()[0] for j in arm.joints]
    np.testing.assert_array_equal(arm.q_lower, lower)
    np.testing.assert_array_equal(arm.q_upper, upper)
    assert np.all((arm.q0 > arm.q_lower) & (arm.q0 < arm.q_upper))
    assert plant.num_actuators() == n


def test_names_in_registration_order_and_unknown_names_list_them():
    assert robot_names() == list(EXPECTED)
    with pytest.raises(ValueError) as err:
        get_robot("kuka")
    assert str(err.value) == "robot.variant: expected one of 2dof, 3dof, panda, ur5, ur5-wrist-locked, got 'kuka'"
    with pytest.raises(ValueError, match=r"^robot\.variant: expected one of 2dof, "):
        make_robot_plant("UR5")


def test_a_registered_arm_is_usable_by_name_in_a_scenario(user_robot):
    """A copy of the 2-DOF arm under a new name: the same run, bit for bit; another q0 in
    its entry (negative control) changes the run."""
    user_robot(dataclasses.replace(get_robot("2dof"), name="my-arm", description="a copy of the 2-DOF arm"))
    assert robot_names()[-1] == "my-arm" and robot_sizes("my-arm") == (2, 2)
    base = load_scenario("known-jacobian")
    base.duration_s, base.robot.q0, base.robot.v0 = 0.5, [], []  # q0 from the entry
    mine = dataclasses.replace(base, robot=dataclasses.replace(base.robot, variant="my-arm"))
    validate_scenario(mine)
    a, b = simulate(base), simulate(mine)
    np.testing.assert_array_equal(a.e, b.e)
    assert (a.int_e2, a.int_tau2) == (b.int_e2, b.int_tau2)
    user_robot(dataclasses.replace(get_robot("my-arm"), q0=(0.0, 1.5)), replace=True)
    c = simulate(mine)
    assert c.int_e2 != a.int_e2


def test_validator_messages_use_the_registry(user_robot):
    s = load_scenario("ur5-known-jacobian")
    s.robot.variant, s.gains.K_r = "ur5", [10.0] * 6
    with pytest.raises(ValueError) as err:
        validate_scenario(s)
    assert "robots that fit: 2dof, ur5-wrist-locked;" in str(err.value)
    user_robot(dataclasses.replace(get_robot("ur5-wrist-locked"), name="my-ur5-wrist"))
    with pytest.raises(ValueError) as err:
        validate_scenario(s)
    assert "robots that fit: 2dof, ur5-wrist-locked, my-ur5-wrist;" in str(err.value)
    s.robot.variant = "my-ur5-wrist"
    s.gains.K_r = [10.0] * 3
    validate_scenario(s)  # the new entry is accepted as soon as it is registered


def test_register_robot_refuses_bad_entries(user_robot):
    good = dataclasses.replace(get_robot("2dof"), name="x-arm")
    with pytest.raises(ValueError, match="'2dof' is already registered"):
        register_robot(dataclasses.replace(good, name="2dof"))
    for bad, match in [
        (dataclasses.replace(good, name=""), "name must be a non-empty string"),
        (dataclasses.replace(good, q0=()), "q0 of 'x-arm' must be non-empty finite angles"),
        (dataclasses.replace(good, q0=(0.0, float("nan"))), "q0 of 'x-arm'"),
        (dataclasses.replace(good, task_axes=(0, 0)), "task_axes of 'x-arm' must be distinct world axes 0-2"),
        (dataclasses.replace(good, task_axes=(0, 3)), "task_axes of 'x-arm'"),
    ]:
        with pytest.raises(ValueError, match=match):
            register_robot(bad)
    with pytest.raises(TypeError, match="build of 'x-arm' must be callable"):
        register_robot(dataclasses.replace(good, build=None))
    with pytest.raises(TypeError, match="expected a RobotSpec"):
        register_robot({"name": "x-arm"})
    assert "x-arm" not in robot_names()
    user_robot(good)  # control: the good entry registers
    with pytest.raises(ValueError, match="expected one of"):
        unregister_robot("no-such-arm")


def test_add_robot_checks_the_model_against_its_entry(user_robot):
    # the builder's model has 3 joints, the entry says 2
    user_robot(RobotSpec("liar", functools.partial(add_planar_arm, variant="3dof"), q0=(0.0, 1.0), task_axes=(0, 2)))
    with pytest.raises(ValueError, match=r"^robot 'liar': the built model has 3 joints .* says 2 \(len\(q0\)\)"):
        make_robot_plant("liar")
    # q0 outside the model's limits (+-2.618 rad on the planar joints)
    user_robot(dataclasses.replace(get_robot("2dof"), name="far", q0=(0.0, 3.0)))
    with pytest.raises(ValueError, match=r"^robot 'far': q0 \[0\.0, 3\.0\] outside the joint limits"):
        make_robot_plant("far")
    # a builder that does not return an ArmModel
    user_robot(RobotSpec("odd", lambda plant: object(), q0=(0.0,)))
    with pytest.raises(TypeError, match="build must return an ArmModel"):
        make_robot_plant("odd")


def test_options_only_where_the_entry_takes_them():
    plant = MultibodyPlant(0.0)
    arm = add_robot(plant, "2dof", link_mass_scale=2.0)
    assert isinstance(arm, PlanarArmModel)
    add_robot(MultibodyPlant(0.0), "panda", link_mass_scale=1.0)  # the neutral value is dropped
    with pytest.raises(ValueError) as err:
        add_robot(MultibodyPlant(0.0), "panda", link_mass_scale=2.0)
    assert str(err.value) == "faults.link_mass_scale: supported on 2dof, 3dof only, got 2.0 for robot.variant 'panda'"
