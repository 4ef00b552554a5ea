"""The plan registry (systems/control/plans.py): every combination the factory builds gives the same
numbers on its compiled plan and on the numpy path; a law registered once (factory + plan
registry) runs on both paths without edits to the controllers; gains are numeric
parameters of every controller; two contexts of one diagram do not see each other."""

from __future__ import annotations

import dataclasses as dc

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from safl.models.assembly.closed_loop import build_closed_loop
from safl.models.assembly.controller_side import initial_state, scenario_controller
from safl.models.robots.planar import make_planar_arm_plant
from safl.models.robots.registry import make_robot_plant
from safl.models.scenarios.io import load_scenario
from safl.systems.closed_loop import make_sampled
from safl.systems.control import factory, plans
from safl.systems.control.config import AflConfig
from safl.systems.control.controller import TaskSpaceController
from safl.systems.control.kernels import HAVE_NUMBA
from safl.systems.control.kernels.steps import known_afl_controller, known_afl_euler
from safl.systems.control.laws import TaskLawBase, float_copy
from safl.systems.control.names import PEER_CONTROLLER_NAMES
from safl.systems.control.sampled import SampledTaskSpaceController
from safl.systems.sim_to_real.config import SimToRealConfig

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed: no compiled plans")

RTOL = 1e-12
PORTS = ("actuation", "task_error", "r", "task_position", "squared_norms", "sigma_min")

#: arm -> (plant maker, scenario of its gains, laws that apply)
ARMS = {
    "2dof": (lambda: make_planar_arm_plant("2dof"), "known-jacobian", ("known", "uncertain")),
    "3dof": (lambda: make_planar_arm_plant("3dof"), "redundant", ("redundant",)),
    "ur5": (lambda: make_robot_plant("ur5"), "ur5-redundant", ("redundant",)),
}
#: compensators with a compiled part (the others run the numpy path by construction)
COMPILED = {"afl", "afl-fixed", "afl-fixed-fair"}
#: the peers (float-only model-based systems, tests/test_peers.py) are not in the plans' registry
ADAPTIVE = [name for name in factory.CONTROLLERS if name != "computed-torque" and name not in PEER_CONTROLLER_NAMES]


def _build(arm_name, law, controller):
    make, scenario, _ = ARMS[arm_name]
    plant, arm = make()
    sc = load_scenario(scenario)
    m = len(arm.task_axes)
    options = factory.ControllerOptions(
        subtask=getattr(sc.law, "subtask", None), chi_ranges=np.tile([-1.0, 1.0], (5, m, 1))
    )
    c = factory.make_task_space_controller(
        plant,
        arm.joints,
        arm.end_effector_frame,
        p_EP=arm.p_EP,
        task_axes=arm.task_axes,
        law=law,
        controller=controller,
        config=sc.gains,
        seed=1,
        options=options,
    )
    q0, v0 = initial_state(sc, arm)
    return plant, arm, sc, c, np.concatenate([q0, v0])


def _twin(c, *, compiled, sensor):
    return TaskSpaceController(
        c.kinematics,
        c.law,
        c.compensator,
        c.K_r,
        initial_estimates=c.initial_estimates(),
        measured_task_input=sensor,
        compiled=compiled,
    )


def _random_point(rng, c, x0_state):
    n = c.num_joints
    nq = len(x0_state) // 2
    state = x0_state + np.concatenate([rng.normal(scale=0.05, size=nq), rng.normal(scale=0.3, size=nq)])
    meas = c.kinematics.measure(state)
    # (a pose: x = [p; Q] (7), desired [p_d, Q_d; v_d, omega_d; a_d, alpha_d] (19))
    desired = np.concatenate(
        [meas.x + rng.normal(scale=0.01, size=meas.x.size), rng.normal(scale=0.05, size=2 * c.num_task)]
    )
    task = np.concatenate([meas.x[: c.num_task] + rng.normal(scale=1e-3, size=c.num_task), meas.xdot])
    theta = c.initial_estimates() + rng.normal(scale=0.01, size=c.num_estimates)
    assert n == len(c.K_r)
    return state, desired, task, theta


def _continuous_outputs(c, state, desired, task, theta, gains=None):
    ctx = c.CreateDefaultContext()
    c.get_input_port_estimated_state().FixValue(ctx, state)
    c.get_input_port_desired_trajectory().FixValue(ctx, desired)
    if c.has_measured_task_input:
        c.get_input_port_measured_task_state().FixValue(ctx, task)
    if c.num_estimates:
        ctx.SetContinuousState(theta)
    for name, value in (gains or {}).items():
        c.set_gain(ctx, name, value)
    out = {p: c.GetOutputPort(p).Eval(ctx).copy() for p in PORTS}
    der = c.AllocateTimeDerivatives()
    c.CalcTimeDerivatives(ctx, der)
    out["derivatives"] = der.CopyToVector()
    return out


def _sampled_update(s, state, desired, task, theta, gains=None):
    """The discrete state after one periodic update, through the context (the Euler plan's
    kernel when it has one), and ``step`` (the pure function)."""
    ctx = s.CreateDefaultContext()
    s.get_input_port_estimated_state().FixValue(ctx, state)
    s.get_input_port_desired_trajectory().FixValue(ctx, desired)
    if s.has_measured_task_input:
        s.get_input_port_measured_task_state().FixValue(ctx, task)
    for name, value in (gains or {}).items():
        s.set_gain(ctx, name, value)
    s.write_estimates(ctx, theta)
    values = s.AllocateDiscreteVariables()
    s._periodic_update(ctx, values)
    held = ctx.get_discrete_state(0).CopyToVector()
    stepped = s.step(held, state, desired, 0.0, task if s.has_measured_task_input else None, s._gain_parameters(ctx))
    return values.get_vector(0).CopyToVector(), stepped


def _agree(a, b, what):
    for k in a:
        scale = max(1.0, float(np.nanmax(np.abs(b[k]))) if np.size(b[k]) else 1.0)
        np.testing.assert_allclose(a[k], b[k], rtol=RTOL, atol=RTOL * scale, err_msg=f"{what}: {k}")


def _combinations():
    for arm_name, (_, _, laws) in ARMS.items():
        for law in laws:
            for controller in ADAPTIVE:
                if arm_name == "ur5" and controller not in ("afl", "pd"):
                    continue  # (the other compensators are the same code on a bigger arm)
                yield arm_name, law, controller


@pytest.mark.parametrize("arm_name,law,controller", list(_combinations()))
def test_every_combination_compiled_and_numpy_paths_agree(rng, arm_name, law, controller):
    """Continuous (all outputs and the derivative) and sampled (Euler and RK4, periodic
    update and step), with and without an external task sensor: the compiled route of the
    registry against ``compiled=False``, at random points, to 1e-12."""
    plant, arm, sc, c, x0 = _build(arm_name, law, controller)
    expect_plan = controller in COMPILED
    for sensor in (False, True):
        fast, ref = _twin(c, compiled=True, sensor=sensor), _twin(c, compiled=False, sensor=sensor)
        assert (fast._plan is not None) == expect_plan and ref._plan is None
        if expect_plan and law in ("known", "redundant"):
            assert fast._plan.name == f"{law}+afl"  # the one-call kernel, also with the sensor
        for scheme in ("euler", "rk4"):
            s_fast = SampledTaskSpaceController.from_continuous(fast, scheme=scheme, quadrature=True)
            s_ref = SampledTaskSpaceController.from_continuous(ref, scheme=scheme, quadrature=True)
            assert (s_fast._euler is not None) == (expect_plan and scheme == "euler" and law != "uncertain")
            for _ in range(2):
                point = _random_point(rng, c, x0)
                if scheme == "euler":
                    _agree(_continuous_outputs(fast, *point), _continuous_outputs(ref, *point), "continuous")
                a, b = _sampled_update(s_fast, *point), _sampled_update(s_ref, *point)
                _agree({"update": a[0], "step": a[1]}, {"update": b[0], "step": b[1]}, f"sampled {scheme}")
                np.testing.assert_array_equal(a[0], a[1])  # the periodic update is the step
    # negative control: another K_r[0] in the compiled controller's context is seen
    point = _random_point(rng, c, x0)
    fast = _twin(c, compiled=True, sensor=False)
    moved = _continuous_outputs(fast, *point, gains={"K_r[0]": 1.5 * c.K_r[0]})
    base = _continuous_outputs(_twin(c, compiled=False, sensor=False), *point)
    with pytest.raises(AssertionError):
        _agree({"actuation": moved["actuation"]}, {"actuation": base["actuation"]}, "K_r")


# --------------------------------------------------------------------- a law registered once
class ExplicitKnownLaw(TaskLawBase):
    """(7), (9) written out with numpy's solve and SVD (a law defined only in this test):
    ``e = x_d - x``, ``r = J^{-1}(xdot_d + alpha e) - qdot``."""

    spec_kind: str | None = None  # the kind its compiled() announces (None: no compiled part)

    def __init__(self, config: AflConfig, kin, options):
        self.alpha = np.asarray(config.alpha, dtype=float)
        self.min_sigma = float(config.min_sigma_J)
        self.parameter_names = tuple(f"alpha[{i}]" for i in range(kin.num_task))

    def default_parameters(self):
        return self.alpha.copy()

    def evaluate(self, meas, x_d, xdot_d, theta, time, params=None):
        from safl.systems.control.laws import LawOutput

        alpha = self.alpha if params is None else params
        e = x_d - meas.x
        r = np.linalg.solve(meas.J, xdot_d + alpha * e) - meas.v
        s = float(np.linalg.svd(meas.J, compute_uv=False)[-1])
        return LawOutput(e=e, r=r, J_e=meas.J, theta_dot=np.zeros(0), sigma_min=s)

    def compiled(self):
        if self.spec_kind is None:
            return None
        return plans.CompiledSpec(self.spec_kind, (self.min_sigma,), float_copy)


def test_a_law_registered_once_runs_on_both_paths(rng, monkeypatch):
    """Registered in the factory's LAWS (and, for the compiled route, its kernel in the plan
    registry), the test's law runs without any edit to the controllers: numpy path,
    numpy law + compiled AFL, and its own one-call plan; the three agree (negative control:
    another alpha in the law is seen)."""
    monkeypatch.setitem(factory.LAWS, "explicit-known", ExplicitKnownLaw)
    monkeypatch.setattr(plans, "PLANS", dict(plans.PLANS))
    plant, arm = make_planar_arm_plant("2dof")

    def build(**kw):
        return factory.make_task_space_controller(
            plant,
            arm.joints,
            arm.end_effector_frame,
            p_EP=arm.p_EP,
            task_axes=arm.task_axes,
            law="explicit-known",
            **kw,
        )

    c = build()
    x0 = np.array([0.1, 1.4, 0.0, 0.0])
    numpy_path = _twin(c, compiled=False, sensor=False)
    assert numpy_path._plan is None and c._plan.name == "numpy-law+afl"
    monkeypatch.setattr(ExplicitKnownLaw, "spec_kind", "explicit-known")
    assert _twin(c, compiled=True, sensor=False)._plan.name == "numpy-law+afl"  # a kind without a plan
    plans.register_plan(
        "explicit-known", "afl", plans.chain_plan("explicit+afl", known_afl_controller, known_afl_euler)
    )
    one_call = _twin(c, compiled=True, sensor=False)
    assert one_call._plan.name == "explicit+afl"
    for _ in range(3):
        point = _random_point(rng, c, x0)
        ref = _continuous_outputs(numpy_path, *point)
        _agree(_continuous_outputs(c, *point), ref, "numpy law + compiled AFL")
        _agree(_continuous_outputs(one_call, *point), ref, "one-call plan")
        s_fast = SampledTaskSpaceController.from_continuous(one_call)
        s_ref = SampledTaskSpaceController.from_continuous(numpy_path)
        assert s_fast._euler is known_afl_euler and s_ref._plan is None
        _agree({"u": _sampled_update(s_fast, *point)[0]}, {"u": _sampled_update(s_ref, *point)[0]}, "sampled")
    other = build(config=dc.replace(AflConfig(), alpha=[3.0, 3.0]))
    with pytest.raises(AssertionError):
        _agree(_continuous_outputs(other, *point), ref, "alpha")


# --------------------------------------------------------------------- gains as parameters
def _gain_name(c) -> str:
    names = [n for names in c.get_parameter_names().values() for n in names]
    return "K_r[0]" if "K_r[0]" in names else "alpha[0]"


def _changed_config(config: AflConfig, name: str) -> AflConfig:
    if name == "K_r[0]":
        return dc.replace(config, K_r=[1.5 * config.K_r[0], *config.K_r[1:]])
    return dc.replace(config, alpha=[1.5 * config.alpha[0], *config.alpha[1:]])


@pytest.mark.parametrize("controller", [c for c in factory.CONTROLLERS if c not in PEER_CONTROLLER_NAMES])
def test_set_gain_on_every_controller_the_factory_returns(rng, controller):
    """``set_gain`` on the continuous controller and on its sampled twin (make_sampled)
    gives the torque of a controller built with that gain in its config (an independent
    construction); negative control: the unchanged controller's torque differs."""
    plant, arm = make_planar_arm_plant("2dof")
    options = factory.ControllerOptions(chi_ranges=np.tile([-1.0, 1.0], (5, 2, 1)))
    config = AflConfig()

    def build(cfg):
        return factory.make_task_space_controller(
            plant,
            arm.joints,
            arm.end_effector_frame,
            p_EP=arm.p_EP,
            task_axes=arm.task_axes,
            controller=controller,
            config=cfg,
            options=options,
        )

    state = np.array([0.1, 1.4, 0.3, -0.2])
    desired = np.array([0.62, 0.28, 0.05, -0.02, 0.3, 0.1])
    for sampled in (False, True):
        wrap = (lambda c: make_sampled(c, SimToRealConfig(period_s=1e-3))) if sampled else (lambda c: c)
        c, ref = wrap(build(config)), None
        name = _gain_name(c)
        ref = wrap(build(_changed_config(config, name)))
        value = 1.5 * (config.K_r[0] if name == "K_r[0]" else config.alpha[0])

        def torque(system, gain=None):
            ctx = system.CreateDefaultContext()
            system.get_input_port_estimated_state().FixValue(ctx, state)
            system.get_input_port_desired_trajectory().FixValue(ctx, desired)
            if gain is not None:
                system.set_gain(ctx, name, gain)
            if isinstance(system, SampledTaskSpaceController):  # the torque of one periodic update
                values = system.AllocateDiscreteVariables()
                system._periodic_update(ctx, values)
                return values.get_vector(0).CopyToVector()[system.state_layout.tau_pending]
            return system.get_output_port_actuation().Eval(ctx).copy()

        got, want = torque(c, value), torque(ref)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        assert not np.allclose(torque(c), want, rtol=1e-6)  # negative control


def test_from_continuous_keeps_the_context_gains(rng):
    """Gains changed in the continuous controller's context reach its sampled twin (given
    the context); without it the twin has the defaults (negative control)."""
    plant, arm = make_planar_arm_plant("2dof")
    c = factory.make_task_space_controller(
        plant, arm.joints, arm.end_effector_frame, p_EP=arm.p_EP, task_axes=arm.task_axes
    )
    ctx = c.CreateDefaultContext()
    changed = {"K_r[1]": 7.5, "alpha[0]": 3.25, "Gamma_w": 0.5, "k_p": 0.125}
    for name, value in changed.items():
        c.set_gain(ctx, name, value)
    s = SampledTaskSpaceController.from_continuous(c, context=ctx)
    plain = SampledTaskSpaceController.from_continuous(c)
    s_ctx, plain_ctx = s.CreateDefaultContext(), plain.CreateDefaultContext()
    for name, value in changed.items():
        (index,) = [i for i, names in s.get_parameter_names().items() if name in names]
        position = s.get_parameter_names()[index].index(name)
        assert s_ctx.get_numeric_parameter(index).GetAtIndex(position) == value
        assert plain_ctx.get_numeric_parameter(index).GetAtIndex(position) != value
    for a, b in zip(s._gain_parameters(s_ctx), c._gain_parameters(ctx)):
        np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------- contexts are independent
def _loop(compiled: bool):
    sc = load_scenario("redundant")

    def make(plant, arm, s):
        c = scenario_controller(plant, arm, s)
        return _twin(c, compiled=compiled, sensor=False)

    return sc, build_closed_loop(sc, controller_factory=make)


@pytest.mark.parametrize("compiled", [True, False])
def test_two_contexts_of_one_diagram_advanced_alternately(compiled):
    """Two contexts of one diagram (different initial joint positions) advanced alternately
    end exactly where each ends when advanced alone (bit for bit): no measurement, scratch
    state or gains are shared between contexts. Negative control: the two runs differ."""
    sc, loop = _loop(compiled)
    diagram, plant = loop.diagram, loop.plant
    q0, v0 = initial_state(sc, loop.arm)

    def context(offset):
        ctx = diagram.CreateDefaultContext()
        pc = plant.GetMyMutableContextFromRoot(ctx)
        plant.SetPositions(pc, q0 + offset)
        plant.SetVelocities(pc, v0)
        return ctx

    offsets = (np.zeros(3), np.array([0.02, -0.03, 0.01]))
    times = np.linspace(0.02, 0.2, 6)
    alone = []
    for off in offsets:
        sim = Simulator(diagram, context(off))
        for t in times:
            sim.AdvanceTo(t)
        alone.append(sim.get_context().get_continuous_state_vector().CopyToVector())
    sims = [Simulator(diagram, context(off)) for off in offsets]
    for t in times:
        for sim in sims:
            sim.AdvanceTo(t)
    for sim, want in zip(sims, alone):
        np.testing.assert_array_equal(sim.get_context().get_continuous_state_vector().CopyToVector(), want)
    assert not np.allclose(alone[0], alone[1])


# --------------------------------------------------------------------- square spatial arms
@pytest.mark.parametrize(
    "scenario,plan_name,m,n",
    [
        ("ur5-known-jacobian", "known+afl", 3, 3),
        ("ur5-pose", "known+afl (pose)", 6, 6),
        ("panda-pose", "redundant+afl (pose)", 6, 7),
    ],
)
def test_square_spatial_arms_on_the_compiled_known_plan(rng, scenario, plan_name, m, n):
    """m = n = 3 (the UR5 with its wrist locked, 3-D position) and m = n = 6 (the UR5's full
    pose: the pose kinematics and the reduction to [p_d - p; L eps_e] compiled too): the known
    law's one-call compiled plan against the numpy path at random points, continuous and
    sampled (Euler), to 1e-12 (the planar 2dof arm is the only other square arm above); the
    Panda's pose (m = 6 < n = 7) on the redundant plan likewise."""
    sc = load_scenario(scenario)
    plant, arm = make_robot_plant(sc.robot.variant)
    c = scenario_controller(plant, arm, sc)
    q0, v0 = initial_state(sc, arm)
    x0 = np.concatenate([q0, v0])
    fast, ref = _twin(c, compiled=True, sensor=False), _twin(c, compiled=False, sensor=False)
    assert fast._plan is not None and fast._plan.name == plan_name and ref._plan is None
    assert (c.num_task, c.num_joints) == (m, n)
    s_fast = SampledTaskSpaceController.from_continuous(fast, scheme="euler", quadrature=True)
    s_ref = SampledTaskSpaceController.from_continuous(ref, scheme="euler", quadrature=True)
    assert s_fast._euler is not None and s_fast._chain is not None and s_ref._chain is None
    for _ in range(3):
        point = _random_point(rng, c, x0)
        _agree(_continuous_outputs(fast, *point), _continuous_outputs(ref, *point), "continuous")
        a, b = _sampled_update(s_fast, *point), _sampled_update(s_ref, *point)
        _agree({"update": a[0], "step": a[1]}, {"update": b[0], "step": b[1]}, "sampled euler")
    # negative control: another alpha[0] in the compiled controller's context is seen
    point = _random_point(rng, c, x0)
    moved = _continuous_outputs(fast, *point, gains={"alpha[0]": 1.5 * float(sc.gains.alpha[0])})
    base = _continuous_outputs(ref, *point)
    with pytest.raises(AssertionError):
        _agree({"actuation": moved["actuation"]}, {"actuation": base["actuation"]}, "alpha")
