"""The arm on a second physics engine: :class:`safl.systems.engines.mujoco_plant.MujocoPlant` (MuJoCo's
``mj_step``, ``implicitfast``) in place of Drake's ``MultibodyPlant``.

(a) Open loop, from the arm's ``q0`` at rest under a constant torque for 0.5 s, on the 2-DOF
arm and the UR5:

- against Drake's discrete plant at the same 1 ms step: ``|dq| <= 1e-9 rad`` and
  ``|dv| <= 1e-8 rad/s``. Without contacts, joint limits or damping both engines take the
  same semi-implicit (symplectic) Euler step ``v+ = v + h M(q)^-1 (tau - c(q, v) + g(q))``,
  ``q+ = q + h v+`` (``implicitfast`` differs from it only in the implicit damping and
  actuator-gain terms, zero here), so they agree to round-off (measured ~2e-15);
- both against a fine continuous Drake reference (RK3 at accuracy 1e-10): first order, the
  error at 1 ms between 1e-4 and 3e-2 rad (measured 2.6e-3 rad on the 2-DOF arm, 4.3e-3 on
  the UR5) and halved by halving the step (ratio in [1.6, 2.5]): both converge to it;
- negative control: the MuJoCo model without the reflected rotor inertia (``armature``)
  differs from Drake's plant by more than 1e-2 rad (measured 0.13 / 0.44 rad).

(b) Closed loop: ``known-jacobian`` for 5 s on MuJoCo tracks: the RMS task error over
``[3, 5] s`` is within a factor 1.05 of Drake's (the same scenario with
``robot.time_step = 0.001``; measured equal to 1e-12, the steps being the same), and AFL's
is below 0.75 of PD-only's on MuJoCo (measured 1.50 mm vs 2.71 mm).

(c) Bad input: an unknown engine is one line and exit 2 through the CLI; what the MuJoCo
system does not model (faults, sensors, effort meter) is refused naming the field (a
sampled controller is accepted: tests/test_mujoco_sampled.py). The actuators' effort limits
clip the input, as in Drake's discrete plant.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from safl.models.robots.registry import make_robot_plant
from safl.models.scenarios.io import load_scenario, validate_scenario
from safl.systems.checks import ConfigError

from safl.cli import main

mujoco = pytest.importorskip("mujoco")
from safl.analysis.runs.simulation import simulate  # noqa: E402
from safl.systems.engines.mujoco_model import mujoco_model  # noqa: E402
from safl.systems.engines.mujoco_plant import MujocoPlant  # noqa: E402

T_OPEN = 0.5  # s
SAME_STEP_Q_TOL = 1e-9  # rad
SAME_STEP_V_TOL = 1e-8  # rad/s
#: the constant torque [N m] per actuator, scaled per arm (moves every joint by ~0.1-2 rad in 0.5 s)
TORQUE_SCALE = {"2dof": 1.0, "ur5": 5.0}


def _q0(plant, arm) -> np.ndarray:
    q0 = plant.GetDefaultPositions()
    for k, j in enumerate(arm.joints):
        q0[j.position_start()] = arm.q0[k]
    return q0


def _torque(variant: str, nu: int) -> np.ndarray:
    return np.linspace(0.5, -0.3, nu) * TORQUE_SCALE[variant]


def _drake_final(variant: str, time_step: float) -> np.ndarray:
    """``[q; v]`` after :data:`T_OPEN` on Drake's plant (``time_step = 0``: RK3 at accuracy 1e-10)."""
    plant, arm = make_robot_plant(variant, time_step)
    b = DiagramBuilder()
    b.AddSystem(plant)
    src = b.AddSystem(ConstantVectorSource(_torque(variant, plant.num_actuated_dofs())))
    b.Connect(src.get_output_port(), plant.get_actuation_input_port())
    sim = Simulator(b.Build())
    if time_step == 0:
        ApplySimulatorConfig(SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-10), sim)
    pc = plant.GetMyMutableContextFromRoot(sim.get_mutable_context())
    plant.SetPositions(pc, _q0(plant, arm))
    sim.AdvanceTo(T_OPEN)
    return plant.GetPositionsAndVelocities(pc)


def _mujoco_final(variant: str, timestep: float, armature: bool = True) -> tuple[np.ndarray, int]:
    """``([q; v], nq)`` after :data:`T_OPEN` on the MuJoCo system (Drake's order)."""
    plant, arm = make_robot_plant(variant)
    model, info = mujoco_model(plant, arm, timestep=timestep, armature=armature)
    mp = MujocoPlant(
        model,
        info,
        num_positions=plant.num_positions(),
        num_velocities=plant.num_velocities(),
        num_actuated_dofs=plant.num_actuated_dofs(),
        q0=_q0(plant, arm),
    )
    b = DiagramBuilder()
    b.AddSystem(mp)
    src = b.AddSystem(ConstantVectorSource(_torque(variant, plant.num_actuated_dofs())))
    b.Connect(src.get_output_port(), mp.get_input_port_actuation())
    sim = Simulator(b.Build())
    sim.AdvanceTo(T_OPEN)
    x = mp.get_output_port_state().Eval(mp.GetMyContextFromRoot(sim.get_context()))
    return np.asarray(x), plant.num_positions()


@pytest.mark.parametrize("variant", ["2dof", "ur5"])
def test_open_loop_matches_drake_discrete_and_converges(variant):
    mj, nq = _mujoco_final(variant, 1e-3)
    dk = _drake_final(variant, 1e-3)
    assert np.abs(mj[:nq] - dk[:nq]).max() <= SAME_STEP_Q_TOL
    assert np.abs(mj[nq:] - dk[nq:]).max() <= SAME_STEP_V_TOL
    ref = _drake_final(variant, 0.0)
    err_1ms = np.abs(mj[:nq] - ref[:nq]).max()
    assert 1e-4 <= err_1ms <= 3e-2, err_1ms
    mj_half, _ = _mujoco_final(variant, 5e-4)
    dk_half = _drake_final(variant, 5e-4)
    for name, half in (("mujoco", mj_half), ("drake", dk_half)):
        ratio = err_1ms / np.abs(half[:nq] - ref[:nq]).max()
        assert 1.6 <= ratio <= 2.5, (name, ratio)
    # negative control: no reflected rotor inertia
    wrong, _ = _mujoco_final(variant, 1e-3, armature=False)
    assert np.abs(wrong[:nq] - dk[:nq]).max() > 1e-2


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the 1e308 N m input, on purpose
def test_ports_and_non_finite_state():
    plant, arm = make_robot_plant("2dof")
    mp = MujocoPlant.from_plant(plant, arm)
    assert mp.get_input_port_actuation().get_name() == "actuation"
    assert mp.get_input_port_actuation().size() == plant.num_actuated_dofs()
    assert mp.get_output_port_state().get_name() == "state"
    assert mp.get_output_port_state().size() == plant.num_multibody_states()
    b = DiagramBuilder()
    b.AddSystem(mp)
    src = b.AddSystem(ConstantVectorSource(np.full(plant.num_actuated_dofs(), np.inf)))
    b.Connect(src.get_output_port(), mp.get_input_port_actuation())
    sim = Simulator(b.Build())
    with pytest.raises(RuntimeError, match=r"non-finite actuation at t = 0 s"):
        sim.AdvanceTo(0.01)
    # a finite torque beyond MuJoCo's bound on a valid value (no effort limits): MuJoCo would zero it
    model, info = mujoco_model(plant, arm)
    b = DiagramBuilder()
    mp = b.AddSystem(MujocoPlant(model, info, num_positions=2, num_velocities=2, num_actuated_dofs=2))
    src = b.AddSystem(ConstantVectorSource(np.full(plant.num_actuated_dofs(), 1e308)))
    b.Connect(src.get_output_port(), mp.get_input_port_actuation())
    sim = Simulator(b.Build())
    with pytest.raises(RuntimeError, match=r"actuation beyond MuJoCo's bound 1e\+10 at t = 0 s"):
        sim.AdvanceTo(0.01)
    # a finite torque whose acceleration overflows (1e9 N m on the light 2-DOF arm): the state check
    b = DiagramBuilder()
    mp = b.AddSystem(MujocoPlant(model, info, num_positions=2, num_velocities=2, num_actuated_dofs=2))
    src = b.AddSystem(ConstantVectorSource(np.full(plant.num_actuated_dofs(), 1e9)))
    b.Connect(src.get_output_port(), mp.get_input_port_actuation())
    sim = Simulator(b.Build())
    with pytest.raises(RuntimeError, match=r"non-finite state after the step at t = 0\.0\d+ s"):
        sim.AdvanceTo(1.0)


def test_effort_limits_clip_the_actuation():
    """As Drake's discrete plant does: 5 N m against a 1 N m limit moves the arm as 1 N m;
    negative control: without the limit it moves differently."""
    plant, arm = make_robot_plant("2dof")
    model, info = mujoco_model(plant, arm)
    sizes = dict(num_positions=2, num_velocities=2, num_actuated_dofs=2, q0=_q0(plant, arm))

    def final(u, limits):
        b = DiagramBuilder()
        mp = b.AddSystem(MujocoPlant(model, info, effort_limits=limits, **sizes))
        src = b.AddSystem(ConstantVectorSource(np.asarray(u, float)))
        b.Connect(src.get_output_port(), mp.get_input_port_actuation())
        sim = Simulator(b.Build())
        sim.AdvanceTo(0.1)
        return mp.get_output_port_state().Eval(mp.GetMyContextFromRoot(sim.get_context()))

    clipped = final([5.0, -5.0], [1.0, 1.0])
    assert np.abs(clipped - final([1.0, -1.0], None)).max() <= 1e-12
    assert np.abs(clipped - final([5.0, -5.0], None)).max() > 1e-3
    with pytest.raises(ValueError, match=r"^effort_limits: expected 2 values > 0"):
        MujocoPlant(model, info, effort_limits=[1.0, 0.0], **sizes)


def _rms_late(res, t0: float = 3.0) -> float:
    late = res.t >= t0
    return float(np.sqrt(np.mean(np.sum(res.e[late] ** 2, axis=1))))


def test_closed_loop_on_mujoco_tracks_like_drake():
    def run(engine: str, controller: str) -> float:
        s = load_scenario("known-jacobian")
        s.duration_s, s.engine, s.controller, s.log_period_s = 5.0, engine, controller, 0.01
        if engine == "drake":
            s.robot.time_step = 0.001
        return _rms_late(simulate(s))

    afl_mj = run("mujoco", "afl")
    afl_drake = run("drake", "afl")
    pd_mj = run("mujoco", "pd")
    assert afl_drake / 1.05 <= afl_mj <= 1.05 * afl_drake, (afl_mj, afl_drake)
    assert afl_mj < 0.75 * pd_mj, (afl_mj, pd_mj)


def test_bad_engine_is_one_line_exit_2(tmp_path, capsys):
    assert main(["simulate", "--engine", "bullet", "--duration", "1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--engine" in err and "drake" in err and "mujoco" in err
    cfg = tmp_path / "e.yaml"
    cfg.write_text("engine: physx\n")
    assert main(["simulate", "--config", str(cfg), "--duration", "1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "engine: expected one of drake, mujoco, got 'physx'" in err


@pytest.mark.parametrize(
    "field, change",
    [
        ("faults", lambda s: setattr(s.faults, "payload_kg", 0.5)),
        ("sim_to_real", lambda s: setattr(s.sim_to_real, "encoder", True)),
        ("effort_beyond_gravity", lambda s: setattr(s, "effort_beyond_gravity", True)),
    ],
)
def test_mujoco_refuses_what_it_does_not_model(field, change):
    s = load_scenario("known-jacobian")
    s.engine = "mujoco"
    validate_scenario(s)  # the plain scenario is fine
    change(s)
    with pytest.raises(ConfigError, match=rf"^{field}: .*engine mujoco"):
        validate_scenario(s)
    s.engine = "drake"  # the same scenario on Drake: accepted
    validate_scenario(s)
