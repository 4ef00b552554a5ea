"""Spatial robot arms from the ``example-robot-data`` package as Drake ``MultibodyPlant`` models.

Three variants (the registry :data:`ARMS`, keyed by the scenario's ``robot.variant``):

- ``"panda"``: Franka Emika Panda, 7 revolute arm joints, fingers welded (closed); task
  point = the flange (origin of ``panda_link8``, 0.107 m beyond joint 7 along its axis).
- ``"ur5"``: Universal Robots UR5, 6 revolute joints; task point = origin of ``tool0``.
- ``"ur5-wrist-locked"``: the UR5 with its three wrist joints welded at 0 rad, 3 driven
  joints (pan, lift, elbow); task point = the wrist centre, the intersection of the
  wrist-1 and wrist-2 axes (origin of ``wrist_2_link``), whose position does not depend
  on the wrist angles. Its 3 x 3 position Jacobian is square (the spatial analogue of the
  paper's locked joint).

How the URDF files are adapted (the text is edited before parsing; the package files are
not modified):

- every ``<collision>`` element is removed: Drake 1.51 with a ``SceneGraph`` refuses the
  ``.stl`` collision meshes (it needs ``.obj``/``.vtk``/``.gltf`` for their convex hulls),
  and the controllers and simulations here use no contact. The ``.dae`` visual meshes are
  kept (illustration only; they show in Meshcat).
- the Panda's finger joints (prismatic, the second one a ``<mimic>`` of the first, which
  makes ``RemoveJoint`` refuse) become ``fixed`` joints and the ``<mimic>`` tags are
  dropped; the UR5's wrist joints become ``fixed`` for the locked variant. A joint made
  fixed keeps its ``<origin>``, i.e. it is welded at position 0.
- ``<transmission>`` (the UR5's ROS ``SimpleTransmission`` with reduction 1), ``<gazebo>``
  and ``<safety_controller>`` blocks are dropped; Drake ignores or misreads them.

Actuators, rotor inertia, friction (none of these are in the files, except the Panda's
negligible ``damping="0.003"``; what is used instead):

- one ``JointActuator`` per driven joint, infinite effort limit (Drake's continuous plant
  does not saturate; the URDF effort limits are kept in :attr:`SpatialArmModel.effort_limits`
  for reporting).
- Panda viscous friction: the zero-velocity slope of the friction model identified by
  Gaz, Cognetti, Oliva, Robuffo Giordano and De Luca, "Dynamic identification of the Franka
  Emika Panda robot with retrieval of feasible parameters using penalty-based
  optimization", IEEE RA-L 4(4), 2019 (the link inertias of the URDF come from the same
  work): ``tau_f = phi1 / (1 + exp(-phi2 (qdot + phi3))) - const``, whose slope at
  ``qdot = 0`` is ``phi1 phi2 s (1 - s)`` with ``s = 1 / (1 + exp(-phi2 phi3))``, i.e.
  0.69, 1.95, 1.54, 1.77, 1.73, 1.26, 1.46 N m s/rad (:data:`PANDA_VISCOUS`). The sigmoid
  saturates at ``phi1`` (0.3 - 1.3 N m) for speeds above about 0.5 rad/s; the linear
  model over-estimates the dissipation there. This is the plant's friction ``F qdot``
  (unknown to the controller).
- UR5 viscous friction: an assumption (no identified values ship with the model): 1.0 N m s/rad
  on the three large drives (pan, lift, elbow) and 0.5 on the wrist drives, the same order
  as the Panda's identified slopes.
- Rotor inertia and gear ratio: an assumption for both arms (the vendors do not publish
  them): harmonic drives of ratio 100 with rotor inertias 1e-5 kg m^2 (large drives; the
  order of a 100 W-class brushless servo rotor) and 2.5e-6 kg m^2 (wrist drives), i.e.
  reflected inertias ``rho G^2`` of 0.1 and 0.025 kg m^2 on the diagonal of ``M``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, Joint, ModelInstanceIndex

#: package name used in the URDFs' ``package://`` URIs
PACKAGE = "example-robot-data"

GEAR_RATIO = 100.0  # assumption (module docstring)
ROTOR_INERTIA_LARGE = 1.0e-5  # [kg m^2], assumption
ROTOR_INERTIA_WRIST = 2.5e-6  # [kg m^2], assumption

#: Gaz et al. (2019) friction parameters phi1 [N m], phi2 [s/rad], phi3 [rad/s] per Panda joint
PANDA_FRICTION_PHI = (
    (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489),
    (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336),
    (0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526),
)


def _sigmoid_slope_at_rest(phi1, phi2, phi3) -> tuple[float, ...]:
    phi1, phi2, phi3 = (np.asarray(v, dtype=float) for v in (phi1, phi2, phi3))
    s = 1.0 / (1.0 + np.exp(-phi2 * phi3))
    return tuple(float(v) for v in phi1 * phi2 * s * (1.0 - s))


#: Panda joint viscous friction [N m s/rad]: slope at rest of the identified friction model
PANDA_VISCOUS = _sigmoid_slope_at_rest(*PANDA_FRICTION_PHI)
#: UR5 joint viscous friction [N m s/rad], assumption (pan, lift, elbow, wrist 1-3)
UR5_VISCOUS = (1.0, 1.0, 1.0, 0.5, 0.5, 0.5)

#: driven joints of the Panda, base to tip
PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
#: driven joints of the UR5, base to tip
UR5_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)

#: nominal initial configurations [rad]: away from the limits and the singularities
PANDA_Q0 = (0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4)  # Franka's "ready" pose
UR5_Q0 = (0.0, -1.2, 1.6, -1.97, -np.pi / 2, 0.0)  # elbow bent, tool pointing down


@dataclass
class SpatialArmModel:
    """What a spatial-arm loader returns.

    Attributes:
        variant: registry name (``"panda"``, ``"ur5"``, ``"ur5-wrist-locked"``).
        model_instance: the arm's model instance in the plant.
        joints: the driven revolute joints, base to tip (torque order), ``n`` of them.
        end_effector_frame: frame ``E`` carrying the task point.
        p_EP: the task point in ``E`` [m], shape ``(3,)``.
        task_axes: world axes of the task coordinates (``(0, 1, 2)``: 3-D position).
        q_lower, q_upper: joint position limits from the URDF [rad], shape ``(n,)``.
        q0: nominal initial configuration [rad], shape ``(n,)``.
        effort_limits: URDF effort limits [N m], shape ``(n,)`` (not enforced by the plant).
        viscous_friction: joint damping set on the plant [N m s/rad], shape ``(n,)``.
        rotor_inertia: actuator rotor inertias [kg m^2], shape ``(n,)``.
        gear_ratio: actuator gear ratios, shape ``(n,)``.
    """

    variant: str
    model_instance: ModelInstanceIndex
    joints: list[Joint]
    end_effector_frame: Frame
    p_EP: np.ndarray
    task_axes: tuple[int, ...]
    q_lower: np.ndarray
    q_upper: np.ndarray
    q0: np.ndarray
    effort_limits: np.ndarray
    viscous_friction: np.ndarray
    rotor_inertia: np.ndarray
    gear_ratio: np.ndarray = field(default_factory=lambda: np.array([]))

    @property
    def num_joints(self) -> int:
        """Number of driven joints ``n``."""
        return len(self.joints)

    def reflected_inertia(self) -> np.ndarray:
        """``rho G^2`` per driven joint [kg m^2] (added to the diagonal of ``M``)."""
        return self.rotor_inertia * self.gear_ratio**2


def package_root() -> Path:
    """Folder that ``package://example-robot-data/`` resolves to.

    Raises:
        ModuleNotFoundError: the ``example-robot-data`` distribution is not installed
            (``pip install 'safl[robots]'``).
    """
    try:
        dist = metadata.distribution(PACKAGE)
    except metadata.PackageNotFoundError as err:
        raise ModuleNotFoundError(
            f"robot models: the '{PACKAGE}' package is not installed; install it with pip install 'safl[robots]'"
        ) from err
    root = Path(str(dist.locate_file(f"cmeel.prefix/share/{PACKAGE}")))
    if not (root / "robots").is_dir():
        raise ModuleNotFoundError(f"robot models: '{PACKAGE}' is installed but {root / 'robots'} is missing")
    return root


def edited_urdf(path: Path, fixed_joints: Sequence[str] = ()) -> str:
    """The URDF text of ``path`` with the edits of the module docstring: collision elements,
    transmissions, gazebo and safety-controller tags and mimic tags removed; the joints
    ``fixed_joints`` turned into fixed joints (welded at position 0).

    Raises:
        ValueError: a name of ``fixed_joints`` is not a joint of the file.
    """
    text = Path(path).read_text()
    text = re.sub(r"<collision\b.*?</collision>", "", text, flags=re.S)
    text = re.sub(r"<transmission\b.*?</transmission>", "", text, flags=re.S)
    text = re.sub(r"<gazebo\b.*?</gazebo>", "", text, flags=re.S)
    text = re.sub(r"<safety_controller\b[^>]*/>", "", text)
    text = re.sub(r"<mimic\b[^>]*/>", "", text)
    for name in fixed_joints:
        pattern = re.compile(r'(<joint\s+name="' + re.escape(name) + r'"\s+type=")(\w+)(")')
        text, count = pattern.subn(r"\1fixed\3", text)
        if count != 1:
            raise ValueError(f"fixed_joints: joint '{name}' not found once in {Path(path).name} (found {count})")
    return text


def _add_model(plant: MultibodyPlant, relative: str, fixed_joints: Sequence[str]) -> tuple[ModelInstanceIndex, dict]:
    if not isinstance(plant, MultibodyPlant):
        raise TypeError(f"plant: expected a MultibodyPlant, got {type(plant).__name__}")
    if plant.is_finalized():
        raise ValueError("plant: must not be finalized yet (call before plant.Finalize())")
    root = package_root()
    parser = Parser(plant)
    if not parser.package_map().Contains(PACKAGE):
        parser.package_map().Add(PACKAGE, str(root))
    text = edited_urdf(root / "robots" / relative, fixed_joints)
    (instance,) = parser.AddModelsFromString(text, "urdf")
    return instance, urdf_effort_limits(text)


def _drive(
    plant: MultibodyPlant,
    instance: ModelInstanceIndex,
    effort_limits: dict,
    names: Sequence[str],
    viscous: Sequence[float],
    rotor: Sequence[float],
) -> tuple[list[Joint], np.ndarray]:
    """Adds one actuator per joint (rotor inertia, gear ratio) and sets the joint damping;
    returns the joints and their URDF effort limits."""
    joints, efforts = [], []
    for name, b, rho in zip(names, viscous, rotor):
        j = plant.GetJointByName(name, instance)
        efforts.append(effort_limits[name])
        j.set_default_damping(float(b))
        act = plant.AddJointActuator(f"{name}_actuator", j)
        act.set_default_rotor_inertia(float(rho))
        act.set_default_gear_ratio(GEAR_RATIO)
        joints.append(j)
    return joints, np.array(efforts)


def urdf_effort_limits(text: str) -> dict[str, float]:
    """``<limit effort=...>`` of every joint in a URDF text [N m] (Drake keeps them only on
    actuators declared by transmissions)."""
    out = {}
    for m in re.finditer(r'<joint\s+name="([^"]+)"[^>]*>(.*?)</joint>', text, flags=re.S):
        lim = re.search(r'<limit\b[^>]*\beffort="([^"]+)"', m.group(2))
        if lim:
            out[m.group(1)] = float(lim.group(1))
    return out


def _model(variant, plant, instance, joints, efforts, frame_name, p_EP, q0, viscous, rotor) -> SpatialArmModel:
    lower = np.array([j.position_lower_limits()[0] for j in joints])
    upper = np.array([j.position_upper_limits()[0] for j in joints])
    q0 = np.asarray(q0, dtype=float)
    if not np.all((q0 > lower) & (q0 < upper)):
        raise AssertionError(f"{variant}: nominal q0 {q0} outside the limits")  # a bug here, not a user error
    return SpatialArmModel(
        variant=variant,
        model_instance=instance,
        joints=joints,
        end_effector_frame=plant.GetFrameByName(frame_name, instance),
        p_EP=np.asarray(p_EP, dtype=float),
        task_axes=(0, 1, 2),
        q_lower=lower,
        q_upper=upper,
        q0=q0,
        effort_limits=efforts,
        viscous_friction=np.asarray(viscous, dtype=float),
        rotor_inertia=np.asarray(rotor, dtype=float),
        gear_ratio=np.full(len(joints), GEAR_RATIO),
    )


def add_panda(plant: MultibodyPlant) -> SpatialArmModel:
    """Adds the Franka Panda (base ``panda_link0`` welded to the world origin, fingers welded)
    to an un-finalized ``plant``; task point = flange (origin of ``panda_link8``)."""
    instance, efforts = _add_model(
        plant, "panda_description/urdf/panda.urdf", ("panda_finger_joint1", "panda_finger_joint2")
    )
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("panda_link0", instance))
    rotor = [ROTOR_INERTIA_LARGE] * 4 + [ROTOR_INERTIA_WRIST] * 3
    joints, efforts = _drive(plant, instance, efforts, PANDA_JOINTS, PANDA_VISCOUS, rotor)
    return _model("panda", plant, instance, joints, efforts, "panda_link8", np.zeros(3), PANDA_Q0, PANDA_VISCOUS, rotor)


def add_ur5(plant: MultibodyPlant) -> SpatialArmModel:
    """Adds the UR5 (``ur5_joint_limited_robot.urdf``: limits +-pi; ``base_link`` at the world
    origin) to an un-finalized ``plant``; task point = origin of ``tool0``."""
    instance, efforts = _add_model(plant, "ur_description/urdf/ur5_joint_limited_robot.urdf", ())
    rotor = [ROTOR_INERTIA_LARGE] * 3 + [ROTOR_INERTIA_WRIST] * 3
    joints, efforts = _drive(plant, instance, efforts, UR5_JOINTS, UR5_VISCOUS, rotor)
    return _model("ur5", plant, instance, joints, efforts, "tool0", np.zeros(3), UR5_Q0, UR5_VISCOUS, rotor)


def add_ur5_wrist_locked(plant: MultibodyPlant) -> SpatialArmModel:
    """Adds the UR5 with wrist joints 1-3 welded at 0 rad; 3 driven joints; task point = the
    wrist centre (origin of ``wrist_2_link``, on the wrist-1 and wrist-2 axes)."""
    instance, efforts = _add_model(plant, "ur_description/urdf/ur5_joint_limited_robot.urdf", UR5_JOINTS[3:])
    rotor = [ROTOR_INERTIA_LARGE] * 3
    joints, efforts = _drive(plant, instance, efforts, UR5_JOINTS[:3], UR5_VISCOUS[:3], rotor)
    return _model(
        "ur5-wrist-locked",
        plant,
        instance,
        joints,
        efforts,
        "wrist_2_link",
        np.zeros(3),
        UR5_Q0[:3],
        UR5_VISCOUS[:3],
        rotor,
    )


#: variant name -> loader(plant) for the scenario field ``robot.variant``
ARMS: dict[str, Callable[[MultibodyPlant], SpatialArmModel]] = {
    "panda": add_panda,
    "ur5": add_ur5,
    "ur5-wrist-locked": add_ur5_wrist_locked,
}


#: variant name -> (driven joints n, task coordinates m), known without loading the model
ARM_SIZES: dict[str, tuple[int, int]] = {
    "panda": (len(PANDA_JOINTS), 3),
    "ur5": (len(UR5_JOINTS), 3),
    "ur5-wrist-locked": (3, 3),
}


def add_arm(plant: MultibodyPlant, variant: str) -> SpatialArmModel:
    """Adds the arm ``variant`` (a key of :data:`ARMS`) to an un-finalized ``plant``.

    Raises:
        ValueError: unknown ``variant`` (the message lists the valid names).
    """
    if variant not in ARMS:
        raise ValueError(f"robot.variant: expected one of {sorted(ARMS)}, got {variant!r}")
    return ARMS[variant](plant)


def make_arm_plant(variant: str, time_step: float = 0.0) -> tuple[MultibodyPlant, SpatialArmModel]:
    """A finalized stand-alone plant holding only the arm (for analysis and tests)."""
    if variant not in ARMS:
        raise ValueError(f"robot.variant: expected one of {sorted(ARMS)}, got {variant!r}")
    plant = MultibodyPlant(time_step)
    arm = ARMS[variant](plant)
    plant.Finalize()
    return plant, arm
