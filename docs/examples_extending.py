"""The worked examples of docs/extending.md, executed by tests/test_docs.py.

Each example adds one thing (a law, a compensator, a robot, a trajectory kind, a scenario),
uses it through safl's ordinary entry points, and checks the result against a formula
written here. Registrations are undone at the end of each example (:func:`registered`), so
running them leaves safl's registries as they were. ``python docs/examples_extending.py``
runs them all and prints what each checked.
"""

from __future__ import annotations

import contextlib
import functools
import tempfile
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from safl.analysis.runs.metrics import compute_metrics
from safl.analysis.runs.simulation import simulate
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.assembly.controller_side import initial_task_position
from safl.models.robots.arms import GEAR_RATIO, ROTOR_INERTIA_LARGE, ROTOR_INERTIA_WRIST
from safl.models.robots.model import RobotSpec
from safl.models.robots.planar import make_planar_arm_plant
from safl.models.robots.registry import make_robot_plant, register_robot, unregister_robot
from safl.models.robots.urdf import load_arm
from safl.models.scenarios.io import dump_scenario, load_scenario
from safl.systems.closed_loop import connect_task_space_controller
from safl.systems.control.compensators import CompensatorBase
from safl.systems.control.config import AflConfig
from safl.systems.control.factory import CONTROLLERS, LAWS, make_task_space_controller
from safl.systems.control.laws import LawOutput, TaskLawBase, check_singularity
from safl.systems.tasks.kinematics import TaskMeasurement
from safl.systems.tasks.trajectories import TRAJECTORY_KINDS, CircleTrajectory, SinusoidalTaskTrajectory


@contextlib.contextmanager
def registered(registry: dict, name: str, entry):
    """``registry[name] = entry`` for the duration of the ``with`` block."""
    if name in registry:
        raise ValueError(f"name: {name!r} is already registered")
    registry[name] = entry
    try:
        yield
    finally:
        del registry[name]


@contextlib.contextmanager
def registered_robot(spec: RobotSpec):
    """``register_robot(spec)`` for the duration of the ``with`` block."""
    register_robot(spec)
    try:
        yield spec
    finally:
        unregister_robot(spec.name)


def _eval_controller(ctrl, plant, q, v, desired):
    """``(tau, r, theta_dot)`` of a controller at one plant state (a context of its own)."""
    ctx = ctrl.CreateDefaultContext()
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.concatenate([q, v]))
    ctrl.get_input_port_desired_trajectory().FixValue(ctx, desired)
    tau = ctrl.get_output_port_actuation().Eval(ctx).copy()
    r = ctrl.get_output_port_r().Eval(ctx).copy()
    theta_dot = ctrl.EvalTimeDerivatives(ctx).CopyToVector() if ctrl.num_estimates else np.zeros(0)
    return tau, r, theta_dot


# ====================================================================== 1. a law
class DampedLeastSquaresLaw(TaskLawBase):
    """``r = J^T (J J^T + lambda^2 I)^{-1} (xdot_d + alpha e) - qdot``: a damped inverse in
    place of ``J^{-1}`` of (9) (equal to it as ``lambda -> 0``). No state, no parameters."""

    def __init__(self, config: AflConfig, damping: float):
        self.alpha = np.asarray(config.alpha, dtype=float)
        self.damping = float(damping)
        self.min_sigma = float(config.min_sigma_J)

    def evaluate(self, meas: TaskMeasurement, x_d, xdot_d, theta, time, params=None) -> LawOutput:
        """(7) and the damped (9) (float only: ``TaskLawBase.scalar_types``)."""
        J = meas.J
        s = check_singularity(J, self.min_sigma, time, meas.q)
        e = x_d - meas.x
        A = J @ J.T + self.damping**2 * np.eye(J.shape[0])
        r = J.T @ np.linalg.solve(A, xdot_d + self.alpha * e) - meas.v
        return LawOutput(e=e, r=r, J_e=J, theta_dot=np.zeros(0), sigma_min=s)


def example_law() -> str:
    """Registers ``LAWS["dls"]`` and checks the controller's torque against the formula."""
    plant, arm = make_planar_arm_plant("2dof")
    config = AflConfig()
    with registered(LAWS, "dls", lambda config, kin, options: DampedLeastSquaresLaw(config, damping=0.05)):
        ctrl = make_task_space_controller(
            plant,
            arm.joints,
            arm.end_effector_frame,
            task_axes=arm.task_axes,
            law="dls",
            controller="pd",
            config=config,
        )
    q, v = np.array([0.1, 1.4]), np.array([0.2, -0.1])
    desired = np.array([0.64, 0.27, 0.01, -0.02, 0.0, 0.0])
    tau, r, _ = _eval_controller(ctrl, plant, q, v, desired)
    meas = ctrl.kinematics.measure(np.concatenate([q, v]))
    e = desired[:2] - meas.x
    J = meas.J
    r_ref = J.T @ np.linalg.solve(J @ J.T + 0.05**2 * np.eye(2), desired[2:4] + np.asarray(config.alpha) * e) - v
    tau_ref = J.T @ e + np.asarray(config.K_r) * r_ref  # (15) with u = 0 (the PD compensator)
    np.testing.assert_allclose(r, r_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tau, tau_ref, rtol=1e-12, atol=1e-12)
    r_undamped = np.linalg.solve(J, desired[2:4] + np.asarray(config.alpha) * e) - v  # (9)
    assert np.max(np.abs(r - r_undamped)) > 1e-4  # control: the comparison tells the damped law from (9)
    assert "dls" not in LAWS
    return f"law 'dls': tau = {np.round(tau, 4)} N m matches J^T e + K_r r with the damped r"


# ====================================================================== 2. a compensator
class IntegralCompensator(CompensatorBase):
    """``u = z``, ``zdot = gamma r``: an integral action on ``r`` (one state per joint).
    ``gamma`` is a Drake numeric parameter of the controller (``parameter_names``)."""

    parameter_names = ("gamma",)

    def __init__(self, num_joints: int, gamma: float):
        self.num_states = num_joints
        self.gamma = float(gamma)

    def default_parameters(self) -> np.ndarray:
        """``[gamma]``."""
        return np.array([self.gamma])

    def initial_state(self, rng: np.random.Generator) -> np.ndarray:
        """``z(0) = 0`` (``rng`` unused)."""
        return np.zeros(self.num_states)

    def evaluate(self, theta, chi, r, params=None):
        """``(u, zdot) = (z, gamma r)``; any scalar type."""
        gamma = self.gamma if params is None else params[0]
        return theta.copy(), gamma * r


def example_compensator() -> str:
    """Registers ``CONTROLLERS["integral"]``; checks the torque, the state derivative and
    that the parameter acts through the context."""
    plant, arm = make_planar_arm_plant("2dof")
    config = AflConfig()
    with registered(CONTROLLERS, "integral", lambda config, kin, options: IntegralCompensator(kin.num_joints, 3.0)):
        ctrl = make_task_space_controller(
            plant,
            arm.joints,
            arm.end_effector_frame,
            task_axes=arm.task_axes,
            law="known",
            controller="integral",
            config=config,
        )
    q, v = np.array([0.0, 1.5]), np.array([0.1, 0.0])
    desired = np.array([0.66, 0.24, 0.0, 0.01, 0.0, 0.0])
    ctx = ctrl.CreateDefaultContext()
    ctrl.get_input_port_estimated_state().FixValue(ctx, np.concatenate([q, v]))
    ctrl.get_input_port_desired_trajectory().FixValue(ctx, desired)
    z = np.array([0.5, -0.25])
    ctx.SetContinuousState(z)
    tau = ctrl.get_output_port_actuation().Eval(ctx)
    r = ctrl.get_output_port_r().Eval(ctx)
    meas = ctrl.kinematics.measure(np.concatenate([q, v]))
    e = desired[:2] - meas.x
    np.testing.assert_allclose(tau, meas.J.T @ e + np.asarray(config.K_r) * r + z, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ctrl.EvalTimeDerivatives(ctx).CopyToVector(), 3.0 * r, rtol=1e-12)
    ctrl.set_gain(ctx, "gamma", 7.0)  # a numeric parameter: changed in the context, no rebuild
    np.testing.assert_allclose(ctrl.EvalTimeDerivatives(ctx).CopyToVector(), 7.0 * r, rtol=1e-12)
    assert ctrl.num_estimates == 2 and "integral" not in CONTROLLERS
    return "compensator 'integral': tau = J^T e + K_r r + z, zdot = gamma r (gamma 3 -> 7 via set_gain)"


# ====================================================================== 3. a robot
TWO_LINK_URDF = """<?xml version="1.0"?>
<robot name="two_link_xy">
  <link name="base"/>
  <link name="upper">
    <inertial><origin xyz="0.2 0 0"/><mass value="1.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.016" iyz="0" izz="0.016"/></inertial>
  </link>
  <link name="fore">
    <inertial><origin xyz="0.15 0 0"/><mass value="0.7"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial>
  </link>
  <joint name="weld" type="fixed"><parent link="world"/><child link="base"/></joint>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="10"/><dynamics damping="0.1"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/><origin xyz="0.4 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="100" velocity="10"/><dynamics damping="0.1"/></joint>
  <transmission name="t_shoulder"><type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m_shoulder"/></transmission>
  <transmission name="t_elbow"><type>transmission_interface/SimpleTransmission</type>
    <joint name="elbow"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m_elbow"/></transmission>
</robot>
"""


def example_robot() -> str:
    """Any ``MultibodyPlant`` works from Python: a 2-link arm in the world x-y plane (joints
    about z, gravity along -z, so it plays no role), task point 0.3 m along the forearm,
    task axes (x, y). The AFL controller tracks a circle for 2 s."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    Parser(plant).AddModelsFromString(TWO_LINK_URDF, "urdf")
    plant.Finalize()
    joints = [plant.GetJointByName("shoulder"), plant.GetJointByName("elbow")]
    frame_E = plant.GetBodyByName("fore").body_frame()
    ctrl = builder.AddSystem(
        make_task_space_controller(
            plant,
            joints,
            frame_E,
            p_EP=(0.3, 0.0, 0.0),
            task_axes=(0, 1),
            law="known",
            controller="afl",
            config=AflConfig(),
            seed=0,
        )
    )
    q0 = np.array([0.3, 1.2])
    x0 = np.array([0.4 * np.cos(0.3) + 0.3 * np.cos(1.5), 0.4 * np.sin(0.3) + 0.3 * np.sin(1.5)])  # FK at q0
    traj = builder.AddSystem(CircleTrajectory(center=x0 - [0.03, 0.0], radius=0.03, rate=0.5))
    connect_task_space_controller(builder, plant, ctrl, traj.get_output_port_desired_trajectory(), joints)
    diagram = builder.Build()
    sim = Simulator(diagram)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(sim.get_mutable_context()), q0)
    sim.Initialize()
    ctrl_ctx = ctrl.GetMyContextFromRoot(sim.get_context())
    e0 = float(np.linalg.norm(ctrl.get_output_port_task_error().Eval(ctrl_ctx)))
    sim.AdvanceTo(2.0)
    e1 = float(np.linalg.norm(ctrl.get_output_port_task_error().Eval(ctrl.GetMyContextFromRoot(sim.get_context()))))
    assert e0 < 1e-12  # the circle starts at the arm's tip (phase 0: center + radius e_x)
    assert e1 < 5e-3, e1
    return f"robot from a URDF string: |e(2 s)| = {e1 * 1e3:.3f} mm on a 30 mm circle"


# ====================================================================== 3b. an arm in the registry
#: the xArm7's nominal configuration [rad]: elbow (joint4) and wrist (joint6) bent, inside the limits
XARM7_Q0 = (0.0, -0.3, 0.0, 1.0, 0.0, 1.3, 0.0)

#: the registry entry of a user's arm: the UFactory xArm7 of example-robot-data, loaded by the
#: loader models/robots/arms.py adds the Panda and the UR5 with (edited URDF, one actuator per joint, the same
#: assumed drives: gear ratio 100, rotor inertias 1e-5 / 2.5e-6 kg m^2, viscous friction
#: 1.0 / 0.5 N m s/rad on the large / wrist drives); task: the 3-D position of link7's origin
XARM7 = RobotSpec(
    name="xarm7",
    build=functools.partial(
        load_arm,
        urdf="package://example-robot-data/robots/xarm_description/urdf/xarm7.urdf",
        end_effector_frame="link7",
        viscous_friction=[1.0] * 4 + [0.5] * 3,
        rotor_inertia=[ROTOR_INERTIA_LARGE] * 4 + [ROTOR_INERTIA_WRIST] * 3,
        gear_ratio=GEAR_RATIO,
    ),
    q0=XARM7_Q0,
    description="UFactory xArm7 (example-robot-data), 7 joints, task: 3-D position of link7",
)


def example_registered_arm() -> str:
    """Registers the xArm7 (one :class:`RobotSpec`), selects it in a scenario override file
    (``robot: {variant: xarm7}`` on ``panda-redundant``: the redundant law with its joint-limit
    subtask, 7 joints, 3-D task) and runs 3 s; the AFL controller tracks the circle, PD-only
    on the same run (negative control) does not."""
    with registered_robot(XARM7):
        plant, arm = make_robot_plant("xarm7")
        x0 = initial_task_position(plant, arm, arm.q0)
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, arm.q0)
        M_ii = np.diag(plant.CalcMassMatrix(ctx))
        K_r = np.maximum(2.0, 20.0 * M_ii / M_ii.max())  # the spatial scenarios' rule (their header comments)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "xarm7.yaml"
            path.write_text(
                "robot: {variant: xarm7}\n"
                f"gains: {{K_r: {[round(float(k), 2) for k in K_r]}}}\n"
                f"trajectory: {{center: {[round(float(c), 4) for c in x0]}}}\n"
                "duration_s: 3.0\n"
            )
            sc = load_scenario("panda-redundant", overrides=path)  # validated against the registry entry
            pd = load_scenario("panda-redundant", overrides=path)
        pd.controller = "pd"
        afl_m, pd_m = compute_metrics(simulate(sc)), compute_metrics(simulate(pd))
    assert (sc.robot.variant, sc.law.name, arm.num_joints, arm.num_task) == ("xarm7", "redundant", 7, 3)
    np.testing.assert_allclose(arm.q0, XARM7_Q0, rtol=0, atol=0)  # the entry's q0, filled in by add_robot
    assert afl_m["e_final_norm"] < 2e-3, afl_m["e_final_norm"]
    assert pd_m["e_final_norm"] > 10 * afl_m["e_final_norm"] and pd_m["int_e2"] > 5 * afl_m["int_e2"], (afl_m, pd_m)
    try:
        make_robot_plant("xarm7")
    except ValueError as err:
        assert "xarm7" in str(err) and "panda" in str(err)  # the entry was removed; the message lists the names
    else:
        raise AssertionError("xarm7 is still registered")
    return (
        f"registered arm 'xarm7': 3 s of panda-redundant on it, |e(3 s)| = {afl_m['e_final_norm'] * 1e3:.3f} mm "
        f"(PD only: {pd_m['e_final_norm'] * 1e3:.1f} mm)"
    )


# ====================================================================== 4. a trajectory kind
def vertical_sine(tr) -> SinusoidalTaskTrajectory:
    """``x_d = center + [0, radius sin(rate t + phase)]``, from the fields of
    ``TrajectoryScenario`` (``center``, ``radius``, ``rate``, ``phase``)."""
    return SinusoidalTaskTrajectory(
        offset=tr.center, amplitude=[0.0, tr.radius], frequency=[tr.rate, tr.rate], phase=[0.0, tr.phase]
    )


def example_trajectory() -> str:
    """Registers ``TRAJECTORY_KINDS["vertical-sine"]`` and runs 1 s of a scenario with it."""
    with registered(TRAJECTORY_KINDS, "vertical-sine", vertical_sine):
        sc = load_scenario("known-jacobian")
        sc.trajectory.kind = "vertical-sine"
        sc.trajectory.center = [0.65, 0.25]  # the arm's tip at q0: no initial error
        sc.trajectory.radius, sc.trajectory.rate, sc.trajectory.phase = 0.02, 1.0, 0.0
        sc.duration_s = 1.0
        loop = build_closed_loop(sc)
        x_d, xdot_d, xddot_d = loop.trajectory.evaluate(0.7)
        np.testing.assert_allclose(x_d, [0.65, 0.25 + 0.02 * np.sin(0.7)], rtol=1e-14)
        np.testing.assert_allclose(xdot_d, [0.0, 0.02 * np.cos(0.7)], rtol=1e-14, atol=1e-16)
        metrics = compute_metrics(simulate(sc))
    assert "vertical-sine" not in TRAJECTORY_KINDS
    assert metrics["e_final_norm"] < 1e-2, metrics["e_final_norm"]
    return f"trajectory 'vertical-sine': 1 s run, |e(1 s)| = {metrics['e_final_norm'] * 1e3:.3f} mm"


# ====================================================================== 5. a scenario
def example_scenario() -> str:
    """A scenario file: the committed one with a few fields changed, loaded and validated;
    a misspelt key is refused with a one-line error naming it."""
    base = load_scenario("known-jacobian")
    text = dump_scenario(base)
    text = text.replace("name: known-jacobian", "name: known-jacobian-k100")
    text = text.replace("K_r: [50.0, 20.0]", "K_r: [100.0, 40.0]")
    assert "K_r: [100.0, 40.0]" in text
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "known-jacobian-k100.yaml"
        path.write_text("# Known Jacobian with doubled K_r: an example.\n" + text)
        sc = load_scenario(filename=path)
        assert sc.name == "known-jacobian-k100" and list(sc.gains.K_r) == [100.0, 40.0]
        assert sc.gains.alpha == base.gains.alpha and sc.simulator.accuracy == base.simulator.accuracy
        bad = Path(tmp) / "bad.yaml"
        bad.write_text(text.replace("K_r:", "K_rr:"))
        try:
            load_scenario(filename=bad)
        except ValueError as err:
            message = str(err)
        else:
            raise AssertionError("a misspelt key was accepted")
    assert "K_rr" in message and "\n" not in message, message
    return f"scenario file: loaded with K_r = {list(sc.gains.K_r)}; misspelt key refused: {message[:60]}..."


def run_all() -> dict[str, str]:
    """Runs every example; returns what each one checked."""
    return {
        "law": example_law(),
        "compensator": example_compensator(),
        "robot": example_robot(),
        "registered arm": example_registered_arm(),
        "trajectory": example_trajectory(),
        "scenario": example_scenario(),
    }


if __name__ == "__main__":
    for key, line in run_all().items():
        print(f"{key:>12}: {line}")
