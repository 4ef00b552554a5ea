"""Spatial robot arms from the ``example-robot-data`` package as Drake ``MultibodyPlant`` models.

Three entries of the robot registry (:mod:`safl.models.robots.registry`, keyed by the scenario's
``robot.variant``), each a call of :func:`safl.models.robots.urdf.load_arm` (the loader of a
user's URDF arm, which does the text edits below) with its drive data:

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
  and ``<safety_controller>`` blocks and the ``friction`` attribute of ``<dynamics>`` are
  dropped; Drake ignores or misreads them (joint friction: Drake ignores it with a warning).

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

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, Joint, ModelInstanceIndex  # noqa: F401 (Frame: the inherited annotations)
from safl.models.robots.model import RobotSpec, SpatialArmModel
from safl.models.robots.urdf import PACKAGE, load_arm, package_root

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


_UR5_URDF = "ur_description/urdf/ur5_joint_limited_robot.urdf"
_LARGE, _WRIST = ROTOR_INERTIA_LARGE, ROTOR_INERTIA_WRIST


def _load(plant: MultibodyPlant, urdf: str, frame: str, **options) -> SpatialArmModel:
    if not isinstance(plant, MultibodyPlant):
        raise TypeError(f"plant: expected a MultibodyPlant, got {type(plant).__name__}")
    package_root()  # the one-line error when example-robot-data is missing
    return load_arm(plant, f"package://{PACKAGE}/robots/{urdf}", frame, gear_ratio=GEAR_RATIO, **options)


def add_panda(plant: MultibodyPlant) -> SpatialArmModel:
    """Adds the Franka Panda (base ``panda_link0`` welded to the world origin, fingers welded)
    to an un-finalized ``plant``; task point = flange (origin of ``panda_link8``)."""
    return _load(
        plant,
        "panda_description/urdf/panda.urdf",
        "panda_link8",
        joints=PANDA_JOINTS,
        q0=PANDA_Q0,
        viscous_friction=PANDA_VISCOUS,
        rotor_inertia=[_LARGE] * 4 + [_WRIST] * 3,
        fixed_joints=("panda_finger_joint1", "panda_finger_joint2"),  # the root panda_link0 is welded
        variant="panda",
    )


def add_ur5(plant: MultibodyPlant) -> SpatialArmModel:
    """Adds the UR5 (``ur5_joint_limited_robot.urdf``: limits +-pi; ``base_link`` at the world
    origin) to an un-finalized ``plant``; task point = origin of ``tool0``."""
    return _load(
        plant,
        _UR5_URDF,
        "tool0",
        joints=UR5_JOINTS,
        q0=UR5_Q0,
        viscous_friction=UR5_VISCOUS,
        rotor_inertia=[_LARGE] * 3 + [_WRIST] * 3,
        variant="ur5",
    )


def add_ur5_wrist_locked(plant: MultibodyPlant) -> SpatialArmModel:
    """Adds the UR5 with wrist joints 1-3 welded at 0 rad; 3 driven joints; task point = the
    wrist centre (origin of ``wrist_2_link``, on the wrist-1 and wrist-2 axes)."""
    return _load(
        plant,
        _UR5_URDF,
        "wrist_2_link",
        joints=UR5_JOINTS[:3],
        q0=UR5_Q0[:3],
        viscous_friction=UR5_VISCOUS[:3],
        rotor_inertia=[_LARGE] * 3,
        fixed_joints=UR5_JOINTS[3:],
        variant="ur5-wrist-locked",
    )


# ------------------------------------------------------------------ registry entries
#: the registry entries of these arms (registered by :mod:`safl.models.robots.registry`)
SPECS = (
    RobotSpec(
        name="panda",
        build=add_panda,
        q0=PANDA_Q0,
        description="Franka Emika Panda (example-robot-data), 7 joints, task: 3-D position of the flange",
    ),
    RobotSpec(
        name="ur5",
        build=add_ur5,
        q0=UR5_Q0,
        description="Universal Robots UR5 (example-robot-data), 6 joints, task: 3-D position of tool0",
    ),
    RobotSpec(
        name="ur5-wrist-locked",
        build=add_ur5_wrist_locked,
        q0=UR5_Q0[:3],
        description="the UR5 with its wrist welded, 3 joints, task: 3-D position of the wrist centre",
    ),
)
