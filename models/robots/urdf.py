"""A user's arm from its URDF: one loader for any fixed-base serial arm.

:func:`load_arm` adds the arm described by a URDF file (a path, or a ``package://`` URL
resolved through the package maps Drake knows plus ``example-robot-data``'s) to an
un-finalized ``MultibodyPlant`` and returns the same model object as the presets
(:class:`~safl.models.robots.model.SpatialArmModel`). What it does to the file's text before
parsing (the file itself is not modified), and why:

- ``<collision>`` elements are removed: Drake 1.51 with a ``SceneGraph`` refuses ``.stl``
  collision meshes (its convex hulls need ``.obj``/``.vtk``/``.gltf``), and safl's
  controllers and simulations use no contact. Visual geometry is kept.
- ``<transmission>``, ``<ros2_control>``, ``<gazebo>`` and ``<safety_controller>`` blocks
  are removed: whether the file declares transmissions or not, the loader adds exactly one
  actuator per driven joint (Drake would otherwise warn about non-unit
  ``mechanicalReduction`` values it does not model, and a file without transmissions would
  have no actuators).
- The ``friction=`` attribute of ``<dynamics>`` is removed and reported once per file and
  process (one log line naming the joints): Drake's ``MultibodyPlant`` does not model it and warns on
  every parse. Coulomb friction stays an opt-in fault of the scenario. ``damping=`` is kept
  (viscous friction ``F qdot`` of the plant).
- Joints that are not driven are welded at position 0 (made ``fixed``): mimic joints, and
  every movable joint that is not on the path from the base to the end-effector frame
  (fingers, grippers).
- Relative mesh file names are made absolute (the text is parsed from a string, which has
  no folder of its own).
- ``.stl`` visual meshes, which Drake's Meshcat does not show (it takes ``.obj``, ``.gltf``
  and ``.dae``), are converted once to ``.obj`` with ``trimesh`` into a cache folder
  (:func:`mesh_cache_dir`) and the visual refers to the converted file; without ``trimesh``
  they are kept (the arm then has no visual in Meshcat, which Drake reports).
- A base link that the file does not attach to ``world`` is welded to the world origin
  (a fixed base).

The driven joints are the movable joints on the path from the base to
``end_effector_frame`` (base to tip); a floating or planar joint on that path is an error.
Joint limits come from the file. Rotor inertia: the file's (none in most URDFs) unless
``rotor_inertia`` is given: it is the *reflected* inertia ``rho G^2`` per joint [kg m^2],
added to the diagonal of ``M`` (the actuators are given gear ratio 1). The default is 0: a
URDF as shipped.

The initial configuration: ``q0`` if given; else the first named state of the package's
SRDF (``<group_state>``, in file order) whose ``sigma_min(J(q))`` is at least ten times the
singularity guard ``min_sigma_J``; else the middle of the joint limits under the same test;
else a one-line error asking for ``q0`` (the middle of ``+-2 pi`` limits is the stretched,
singular pose of many arms).
"""

from __future__ import annotations

import logging
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Sequence

import numpy as np
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from safl.models.robots.model import SpatialArmModel
from safl.systems.checks import ConfigError

#: the logger of the one-line load notes (the ignored friction= attributes)
#: package name used in the URDFs' ``package://`` URIs
PACKAGE = "example-robot-data"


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
            f"robot models: the '{PACKAGE}' package is not installed; install it with pip install 'safl[robots]'",
            name=PACKAGE,
        ) from err
    root = Path(str(dist.locate_file(f"cmeel.prefix/share/{PACKAGE}")))
    if not (root / "robots").is_dir():
        raise ModuleNotFoundError(f"robot models: '{PACKAGE}' is installed but {root / 'robots'} is missing")
    return root


def urdf_effort_limits(text: str) -> dict[str, float]:
    """``<limit effort=...>`` of every joint in a URDF text [N m] (Drake keeps them only on
    actuators declared by transmissions)."""
    out = {}
    for m in re.finditer(r'<joint\s+name="([^"]+)"[^>]*>(.*?)</joint>', text, flags=re.S):
        lim = re.search(r'<limit\b[^>]*\beffort="([^"]+)"', m.group(2))
        if lim:
            out[m.group(1)] = float(lim.group(1))
    return out


LOG = logging.getLogger("safl")

#: joint types of a URDF that have one degree of freedom
MOVABLE = ("revolute", "continuous", "prismatic")
#: joint types a fixed-base serial chain cannot hold
UNSUPPORTED = ("floating", "planar")
#: files whose ignored friction= attributes were reported (one line per file and process)
_FRICTION_REPORTED: set[str] = set()
#: the singularity margin a derived q0 must have: sigma_min(J(q0)) >= Q0_SIGMA_FACTOR * min_sigma_J
Q0_SIGMA_FACTOR = 2.0
#: the conditioning a derived q0 must have relative to the arm's reach: sigma_min(J(q0)) / reach [1/rad]
Q0_RELATIVE_SIGMA = 0.1
#: the gravity torque a derived q0 may leave to the null space of the task (which the task
#: feedback does not hold): |(I - J^+ J) g(q0)| <= Q0_NULL_GRAVITY m g reach
Q0_NULL_GRAVITY = 0.04
#: configurations sampled by the q0 search
Q0_SEARCH_SAMPLES = 400
#: the margin to each joint limit of the q0 search, as a fraction of the joint's range
Q0_LIMIT_MARGIN = 0.15


#: a bad robot description: one line naming the field and what is expected (safl's one error type)
RobotConfigError = ConfigError


@dataclass(frozen=True)
class UrdfJoint:
    """One ``<joint>`` of a URDF: its name, type, parent and child link."""

    name: str
    type: str
    parent: str
    child: str
    mimic: bool


@dataclass(frozen=True)
class UrdfTree:
    """The kinematic tree of a URDF text: links, joints and the root link."""

    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    root: str

    def path_to(self, link: str) -> list[UrdfJoint]:
        """Joints from the root to ``link``, base to tip."""
        inbound = {j.child: j for j in self.joints}
        path = []
        while link != self.root:
            if link not in inbound:
                raise RobotConfigError(f"robot.end_effector_frame: link '{link}' is not connected to the base")
            path.append(inbound[link])
            link = inbound[link].parent
        return path[::-1]


# ------------------------------------------------------------------ locating the file
def package_map() -> PackageMap:
    """Drake's default package map plus ``example-robot-data`` (when installed) and the
    packages of ``ROS_PACKAGE_PATH``."""
    pm = PackageMap()
    try:
        root = package_root()
    except ModuleNotFoundError:
        root = None
    if root is not None and not pm.Contains(PACKAGE):
        pm.Add(PACKAGE, str(root))
    pm.PopulateFromRosPackagePath()
    return pm


def resolve_urdf(urdf: str | Path, field: str = "robot.urdf") -> Path:
    """The file of ``urdf``: a path, or a ``package://NAME/...`` URL resolved through
    :func:`package_map`.

    Raises:
        RobotConfigError: an unknown package, a missing file, not a ``.urdf`` file.
    """
    text = str(urdf)
    if text.startswith("package://"):
        name = text[len("package://") :].split("/", 1)[0]
        pm = package_map()
        if not pm.Contains(name):
            raise RobotConfigError(
                f"{field}: package '{name}' is not known (known: {sorted(pm.GetPackageNames())}; "
                f"'{PACKAGE}' needs pip install 'safl[robots]')"
            )
        path = Path(pm.GetPath(name)) / text[len("package://") + len(name) + 1 :]
    elif "://" in text:
        raise RobotConfigError(f"{field}: expected a file path or a package:// URL, got {text!r}")
    else:
        path = Path(text).expanduser()
    if not path.is_file():
        raise RobotConfigError(f"{field}: no file at {str(path)!r}")
    if path.name.lower().endswith((".xacro", ".urdf.xacro")):
        raise RobotConfigError(
            f"{field}: {path.name!r} is a xacro macro file; convert it first: "
            f"xacro {path.name} > {path.name.split('.')[0]}.urdf (ROS's xacro package)"
        )
    if path.suffix.lower() in (".xml", ".mjcf") and "<mujoco" in path.read_text(errors="replace")[:4000]:
        raise RobotConfigError(
            f"{field}: {path.name!r} is a MuJoCo MJCF file; safl reads URDF: export one (e.g. with the mjcf2urdf "
            "converter, or the URDF the arm's vendor publishes)"
        )
    if path.suffix.lower() != ".urdf":
        raise RobotConfigError(f"{field}: expected a .urdf file, got {path.name!r}")
    return path


# ------------------------------------------------------------------ reading the tree
def urdf_tree(text: str, label: str = "robot.urdf") -> UrdfTree:
    """The kinematic tree of the URDF ``text``.

    Raises:
        RobotConfigError: not XML, no ``<robot>``, a joint without parent or child, more
            than one root link (other than ``world``).
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise RobotConfigError(f"{label}: not a valid URDF (XML error: {err})") from None
    if root.tag != "robot":
        raise RobotConfigError(f"{label}: not a URDF (root element <{root.tag}>, expected <robot>)")
    links = tuple(el.get("name") for el in root.findall("link"))
    joints = []
    for el in root.findall("joint"):
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise RobotConfigError(f"{label}: joint '{el.get('name')}' needs a <parent> and a <child> link")
        joints.append(
            UrdfJoint(
                el.get("name"), el.get("type"), parent.get("link"), child.get("link"), el.find("mimic") is not None
            )
        )
    children = {j.child for j in joints}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise RobotConfigError(f"{label}: expected one base link (a tree), found the roots {roots}")
    return UrdfTree(links, tuple(joints), roots[0])


# ------------------------------------------------------------------ editing the text
def _set_joint_type(text: str, name: str, new_type: str) -> str:
    pattern = re.compile(r'(<joint\b[^>]*\bname="' + re.escape(name) + r'"[^>]*\btype=")(\w+)(")')
    text, count = pattern.subn(r"\g<1>" + new_type + r"\g<3>", text)
    if count == 0:  # type= before name=
        pattern = re.compile(r'(<joint\b[^>]*\btype=")(\w+)("[^>]*\bname="' + re.escape(name) + r'")')
        text, count = pattern.subn(r"\g<1>" + new_type + r"\g<3>", text)
    if count != 1:
        raise RobotConfigError(f"robot.urdf: joint '{name}' found {count} times")
    return text


def _absolute_meshes(text: str, folder: Path) -> str:
    def repl(m):
        name = m.group(2)
        if "://" in name:
            return m.group(0)
        return f"{m.group(1)}file://{(folder / name).resolve()}{m.group(3)}"  # a string has no folder

    return re.sub(r'(<mesh\b[^>]*\bfilename=")([^"]+)(")', repl, text)


def mesh_cache_dir() -> Path:
    """Where converted meshes are kept: ``$SAFL_CACHE_DIR/meshes``, else
    ``$XDG_CACHE_HOME/safl/meshes``, else ``~/.cache/safl/meshes``."""

    base = os.environ.get("SAFL_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "safl"
    )
    return Path(base) / "meshes"


def stl_as_obj(stl: Path) -> Path | None:
    """``stl`` converted to Wavefront ``.obj`` (cached by the file's path, size and time);
    ``None`` without ``trimesh`` or when the file cannot be read."""
    try:
        import trimesh
    except ImportError:
        return None
    import hashlib

    st = stl.stat()
    key = hashlib.sha1(f"{stl.resolve()}|{st.st_size}|{st.st_mtime_ns}".encode()).hexdigest()[:16]
    out = mesh_cache_dir() / f"{stl.stem}-{key}.obj"
    if not out.is_file():
        try:
            mesh = trimesh.load(str(stl), force="mesh")
        except Exception:  # noqa: BLE001 - an unreadable mesh only costs the picture
            return None
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f"{out.name}.{os.getpid()}.part")
        mesh.export(str(tmp), file_type="obj")
        tmp.replace(out)  # atomic: parallel loads never read a half-written file
    return out


def _visual_stl_to_obj(text: str, pm: PackageMap) -> str:
    def repl(m):
        name = m.group(2)
        if not name.lower().endswith(".stl"):
            return m.group(0)
        if name.startswith("package://"):
            pkg, _, rel = name[len("package://") :].partition("/")
            if not pm.Contains(pkg):
                return m.group(0)
            path = Path(pm.GetPath(pkg)) / rel
        elif name.startswith("file://"):
            path = Path(name[len("file://") :])
        else:
            return m.group(0)
        obj = stl_as_obj(path) if path.is_file() else None
        return m.group(0) if obj is None else f"{m.group(1)}file://{obj}{m.group(3)}"

    return re.sub(r'(<mesh\b[^>]*\bfilename=")([^"]+)(")', repl, text)


def check_inertials(text: str, label: str) -> None:
    """Refuses physically invalid link data before any work: a mass that is not finite and
    >= 0, a non-finite inertia entry, a rotational inertia that is not positive
    semidefinite (a negative principal moment) or violates the triangle inequality.

    Raises:
        RobotConfigError: one line naming the link.
    """
    for m in re.finditer(r'<link\b[^>]*\bname="([^"]+)"[^>]*>(.*?)</link>', text, flags=re.S):
        name, body = m.group(1), m.group(2)
        inertial = re.search(r"<inertial\b.*?</inertial>", body, flags=re.S)
        if not inertial:
            continue
        block = inertial.group(0)
        mass = re.search(r'<mass\b[^>]*\bvalue="([^"]*)"', block)
        try:
            value = float(mass.group(1)) if mass else 0.0
        except ValueError:
            value = float("nan")
        if not (np.isfinite(value) and value >= 0):
            raise RobotConfigError(
                f"robot.urdf: link '{name}' of {label} has mass {mass.group(1)}; expected a finite value >= 0 kg"
            )
        tensor = re.search(r"<inertia\b([^>]*)/?>", block)
        if not tensor:
            continue
        entries = dict(re.findall(r'\b(i[xyz]{2})="([^"]*)"', tensor.group(1)))
        try:
            I = {k: float(entries.get(k, "0")) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")}
        except ValueError:
            I = {"ixx": float("nan")}
        vals = np.array(list(I.values()))
        if not np.all(np.isfinite(vals)):
            raise RobotConfigError(f"robot.urdf: link '{name}' of {label} has a non-finite inertia entry")
        A = np.array([[I["ixx"], I["ixy"], I["ixz"]], [I["ixy"], I["iyy"], I["iyz"]], [I["ixz"], I["iyz"], I["izz"]]])
        p = np.linalg.eigvalsh(A)
        tol = 1e-9 * max(1e-12, np.abs(p).max())
        if p[0] < -tol or p[2] > p[0] + p[1] + tol:
            raise RobotConfigError(
                f"robot.urdf: link '{name}' of {label} has principal moments of inertia {np.round(p, 9).tolist()} "
                "kg m^2; expected each >= 0 and none larger than the sum of the other two"
            )


def _dedupe_materials(text: str) -> str:
    """A material name defined twice (Drake refuses it): later definitions become references
    to the first (``<material name="N"/>``)."""
    seen: set[str] = set()

    def repl(m):
        name = m.group(1)
        if name in seen:
            return f'<material name="{name}"/>'
        seen.add(name)
        return m.group(0)

    return re.sub(r'<material\s+name="([^"]+)"\s*>.*?</material>', repl, text, flags=re.S)


def edited_text(text: str, folder: Path, weld: Sequence[str]) -> tuple[str, list[str]]:
    """``text`` with the edits of the module docstring; ``weld``: joints made fixed.
    Returns the text and the names of the joints whose ``friction=`` was removed."""
    text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
    for tag in ("collision", "transmission", "ros2_control", "gazebo"):
        text = re.sub(rf"<{tag}\b.*?</{tag}>", "", text, flags=re.S)
    text = re.sub(r"<safety_controller\b[^>]*/>", "", text)
    text = _dedupe_materials(text)
    text = re.sub(r"<mimic\b[^>]*/>", "", text)
    with_friction = []
    for m in re.finditer(r'<joint\b[^>]*\bname="([^"]+)"[^>]*>(.*?)</joint>', text, flags=re.S):
        if re.search(r'<dynamics\b[^>]*\bfriction="([^"]+)"', m.group(2)):
            value = float(re.search(r'<dynamics\b[^>]*\bfriction="([^"]+)"', m.group(2)).group(1))
            if value != 0.0:
                with_friction.append(m.group(1))
    text = re.sub(r'(<dynamics\b[^>]*?)\s+friction="[^"]*"', r"\1", text)
    for name in weld:
        text = _set_joint_type(text, name, "fixed")
    return _visual_stl_to_obj(_absolute_meshes(text, folder), package_map()), with_friction


# ------------------------------------------------------------------ named states
def srdf_states(urdf_path: Path) -> list[tuple[str, dict[str, float]]]:
    """``(name, {joint: value})`` of every ``<group_state>`` of the package's SRDF (the
    file ``../srdf/STEM.srdf`` or ``STEM.srdf`` beside the URDF), in file order; ``[]``
    when there is none."""
    for cand in (urdf_path.parent.parent / "srdf" / f"{urdf_path.stem}.srdf", urdf_path.with_suffix(".srdf")):
        if cand.is_file():
            try:
                root = ET.parse(cand).getroot()
            except ET.ParseError:
                return []
            return [
                (gs.get("name"), {j.get("name"): float(j.get("value")) for j in gs.findall("joint")})
                for gs in root.findall("group_state")
            ]
    return []


# ------------------------------------------------------------------ the loader
def _check_chain(tree: UrdfTree, frame: str, label: str) -> list[UrdfJoint]:
    if frame not in tree.links:
        shown = ", ".join(tree.links[:12]) + (", ..." if len(tree.links) > 12 else "")
        raise RobotConfigError(f"robot.end_effector_frame: no link '{frame}' in {label} (links: {shown})")
    path = tree.path_to(frame)
    for j in path:
        if j.type in UNSUPPORTED:
            raise RobotConfigError(
                f"robot.end_effector_frame: joint '{j.name}' on the path from the base to '{frame}' is {j.type}; "
                f"a fixed-base serial chain is needed"
            )
        if j.type not in MOVABLE + ("fixed",):
            raise RobotConfigError(f"robot.urdf: joint '{j.name}' has the unknown type {j.type!r}")
    driven = [j for j in path if j.type in MOVABLE and not j.mimic]
    if not driven:
        raise RobotConfigError(
            f"robot.end_effector_frame: link '{frame}' has no movable joint between it and the base '{tree.root}'"
        )
    return driven


def driven_joints(path: Path, frame: str) -> list[UrdfJoint]:
    """The driven joints of the URDF file ``path`` for the end-effector link ``frame``
    (the movable, non-mimic joints from the base to it), read from the file's tree."""
    tree = urdf_tree(path.read_text(encoding="utf-8", errors="replace"), f"robot.urdf: {path.name}")
    return _check_chain(tree, frame, path.name)


def _sigma_min(plant, ctx, joints, frame, p_EP, task_axes, q) -> float:
    _set_q(plant, ctx, joints, q)
    Jv = plant.CalcJacobianTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, frame, np.asarray(p_EP, float), plant.world_frame(), plant.world_frame()
    )
    cols = [j.velocity_start() for j in joints]
    return float(np.linalg.svd(Jv[list(task_axes)][:, cols], compute_uv=False)[-1])


def arm_reach(plant, arm: SpatialArmModel, ctx=None) -> float:
    """The arm's reach [m]: the length of the chain from the first driven joint to the task
    point, ``sum_i |p_{i+1} - p_i|`` over the driven joints' origins and ``P`` (constant for
    revolute joints), plus the travel of every prismatic joint (its finite range)."""
    ctx = plant.CreateDefaultContext() if ctx is None else ctx
    W = plant.world_frame()
    pts = [j.frame_on_child().CalcPoseInWorld(ctx).translation() for j in arm.joints]
    pts.append(plant.CalcPointsPositions(ctx, arm.end_effector_frame, np.asarray(arm.p_EP, float), W).ravel())
    reach = float(sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:])))
    for j, lo, hi in zip(arm.joints, arm.q_lower, arm.q_upper):
        if j.type_name() == "prismatic" and np.isfinite(hi - lo):
            reach += float(hi - lo)
    return reach


def _set_q(plant, ctx, joints, q) -> None:
    x = plant.GetPositions(ctx)
    for j, qj in zip(joints, q):
        x[j.position_start()] = qj
    plant.SetPositions(ctx, x)


def wrap_into_limits(q: np.ndarray, arm: SpatialArmModel) -> np.ndarray:
    """``q`` with each revolute value outside its limits moved by a multiple of 2 pi into
    them where the range allows (an SRDF state written in another turn); others unchanged."""
    q = np.array(q, dtype=float)
    for i, j in enumerate(arm.joints):
        if j.type_name() != "revolute" or (arm.q_lower[i] <= q[i] <= arm.q_upper[i]):
            continue
        k = np.ceil((arm.q_lower[i] - q[i]) / (2 * np.pi))
        cand = q[i] + 2 * np.pi * k
        if cand <= arm.q_upper[i]:
            q[i] = cand
    return q


@dataclass(frozen=True)
class Q0Choice:
    """The chosen ``q0`` and why: its source, ``sigma_min(J(q0))`` [m/rad], the reach [m]."""

    q0: np.ndarray
    source: str
    sigma_min: float
    reach: float

    @property
    def relative_sigma(self) -> float:
        """``sigma_min(J(q0)) / reach`` [1/rad]."""
        return self.sigma_min / self.reach if self.reach > 0 else 0.0


def _box(arm: SpatialArmModel) -> tuple[np.ndarray, np.ndarray]:
    lo = np.where(np.isfinite(arm.q_lower), arm.q_lower, -np.pi)
    hi = np.where(np.isfinite(arm.q_upper), arm.q_upper, np.pi)
    return lo, hi


def null_gravity(plant, ctx, arm: SpatialArmModel, q) -> float:
    """``|(I - J^+ J) g(q)| / (m g reach)``: the share of the gravity torque at ``q`` in the
    null space of the task Jacobian (0 for ``n = m``), relative to the arm's weight times reach."""
    _set_q(plant, ctx, arm.joints, q)
    cols = [j.velocity_start() for j in arm.joints]
    J = plant.CalcJacobianTranslationalVelocity(
        ctx,
        JacobianWrtVariable.kV,
        arm.end_effector_frame,
        np.asarray(arm.p_EP, float),
        plant.world_frame(),
        plant.world_frame(),
    )[list(arm.task_axes)][:, cols]
    g = plant.CalcGravityGeneralizedForces(ctx)[cols]
    N = np.eye(len(cols)) - np.linalg.pinv(J) @ J
    mass = sum(plant.get_body(b).default_mass() for b in plant.GetBodyIndices(arm.model_instance))
    weight = mass * np.linalg.norm(plant.gravity_field().gravity_vector()) * arm_reach(plant, arm, ctx)
    return float(np.linalg.norm(N @ g) / weight) if weight > 0 else 0.0


def circle_fits(plant, ctx, arm: SpatialArmModel, q, radius: float, reach: float) -> bool:
    """Whether the circle of ``radius`` about the hand at ``q`` in the world's y-z plane (the
    default path) stays within 90 % of the reach of the first joint's origin (``radius = 0``:
    no path to check, True)."""
    if radius <= 0:
        return True
    _set_q(plant, ctx, arm.joints, q)
    th = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    circle = radius * np.stack([np.zeros_like(th), np.cos(th), np.sin(th)], axis=1)
    base = arm.joints[0].frame_on_child().CalcPoseInWorld(ctx).translation()
    x = plant.CalcPointsPositions(ctx, arm.end_effector_frame, np.asarray(arm.p_EP, float), plant.world_frame())
    return bool(np.max(np.linalg.norm(x.ravel() + circle - base, axis=1)) <= 0.9 * reach)


def _task_jacobian(plant, ctx, arm: SpatialArmModel) -> tuple[np.ndarray, np.ndarray]:
    W = plant.world_frame()
    p_EP = np.asarray(arm.p_EP, float)
    J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV, arm.end_effector_frame, p_EP, W, W)
    x = plant.CalcPointsPositions(ctx, arm.end_effector_frame, p_EP, W).ravel()
    cols = [j.velocity_start() for j in arm.joints]
    axes = list(arm.task_axes)
    return J[axes][:, cols], x[axes]


def circle_sigma(plant, ctx, arm: SpatialArmModel, q, radius: float, points: int = 8) -> float:
    """The smallest ``sigma_min(J)`` along the default circle of ``radius`` about the hand at
    ``q`` (the world's y-z plane), followed from ``q`` by damped Newton steps (3 per point, at
    ``points + 1`` phases from 0; a point not reached to 1 % of the radius counts as 0) [m/rad]."""
    if radius <= 0 or len(arm.task_axes) != 3:
        _set_q(plant, ctx, arm.joints, q)
        return float(np.linalg.svd(_task_jacobian(plant, ctx, arm)[0], compute_uv=False)[-1])
    q = np.array(q, dtype=float)
    _set_q(plant, ctx, arm.joints, q)
    J, x0 = _task_jacobian(plant, ctx, arm)
    c = x0  # the default circle's centre is the hand at q0; the smooth start leads onto it
    worst = np.inf
    for th in np.linspace(0, 2 * np.pi, points + 1):
        target = c + radius * np.array([0.0, np.cos(th), np.sin(th)])
        for _ in range(3):
            _set_q(plant, ctx, arm.joints, q)
            J, x = _task_jacobian(plant, ctx, arm)
            dq = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(len(x)), target - x)
            q = np.clip(q + dq, arm.q_lower, arm.q_upper)
        _set_q(plant, ctx, arm.joints, q)
        J, x = _task_jacobian(plant, ctx, arm)
        if np.linalg.norm(target - x) > 0.01 * radius:
            return 0.0
        worst = min(worst, float(np.linalg.svd(J, compute_uv=False)[-1]))
    return worst


def search_q0(plant, arm: SpatialArmModel, radius: float = 0.0, samples: int = Q0_SEARCH_SAMPLES, seed: int = 0):
    """A well-conditioned, comfortable ``q`` inside the joint limits (seeded sampling).

    Samples ``samples`` configurations uniformly in the limits shrunk by
    :data:`Q0_LIMIT_MARGIN` of each range at both ends (infinite limits count as +-pi);
    keeps those from which the circle of ``radius`` about the hand fits
    (:func:`circle_fits`) and whose gravity in the task's null space is at most
    :data:`Q0_NULL_GRAVITY`; scores the 40 best by ``sigma_min(J(q))`` by the smallest
    ``sigma_min`` along the circle (:func:`circle_sigma`); among those scoring at least 80 %
    of the best, returns the one with the smallest gravity load ``|g(q)|``.

    Returns:
        ``(q, sigma_min(J(q)))``, or ``None`` when no sample qualifies.
    """
    ctx = plant.CreateDefaultContext()
    reach = arm_reach(plant, arm, ctx)
    lo, hi = _box(arm)
    span = hi - lo
    rng = np.random.default_rng(seed)
    Q = lo + Q0_LIMIT_MARGIN * span + (1 - 2 * Q0_LIMIT_MARGIN) * span * rng.random((samples, arm.num_joints))
    cols = [j.velocity_start() for j in arm.joints]
    rows = []
    for q in Q:
        s = _sigma_min(plant, ctx, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes, q)
        if not circle_fits(plant, ctx, arm, q, radius, reach) or null_gravity(plant, ctx, arm, q) > Q0_NULL_GRAVITY:
            continue
        _set_q(plant, ctx, arm.joints, q)
        load = float(np.linalg.norm(plant.CalcGravityGeneralizedForces(ctx)[cols]))
        rows.append((s, load, q))
    if not rows:
        return None
    rows = sorted(rows, key=lambda r: -r[0])[:40]
    scored = [(min(s, circle_sigma(plant, ctx, arm, q, radius)), load, q, s) for s, load, q in rows]
    best = max(r[0] for r in scored)
    _, _, q, s = min((r for r in scored if r[0] >= 0.8 * best), key=lambda r: r[1])
    return q.copy(), s


def choose_q0(
    plant, arm: SpatialArmModel, candidates, min_sigma_J: float, search: bool = True, radius: float = 0.0
) -> Q0Choice:
    """The initial configuration of a URDF arm on the finalized ``plant``.

    The first ``(q, source)`` of ``candidates`` (revolute values wrapped into the limits by
    2 pi, :func:`wrap_into_limits`) inside the joint limits with
    ``sigma_min(J(q)) >= max(Q0_RELATIVE_SIGMA reach, Q0_SIGMA_FACTOR min_sigma_J)`` from
    which the default circle of ``radius`` fits (:func:`circle_fits`) with ``sigma_min(J)`` at
    least half of that along it (:func:`circle_sigma`) and whose gravity torque
    in the task's null space is at most :data:`Q0_NULL_GRAVITY` (:func:`null_gravity`); else,
    with ``search``, the result of :func:`search_q0`.

    Raises:
        RobotConfigError: none qualifies (the message lists what was tried).
    """
    ctx = plant.CreateDefaultContext()
    reach = arm_reach(plant, arm, ctx)
    need = max(Q0_RELATIVE_SIGMA * reach, Q0_SIGMA_FACTOR * min_sigma_J)
    tried = []
    for q, source in candidates:
        q = wrap_into_limits(q, arm)
        if not np.all((q >= arm.q_lower) & (q <= arm.q_upper)):
            tried.append(f"{source}: outside the joint limits")
            continue
        s = _sigma_min(plant, ctx, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes, q)
        if s < need:
            tried.append(f"{source}: sigma_min(J) = {s:.3g}")
        elif not circle_fits(plant, ctx, arm, q, radius, reach):
            tried.append(f"{source}: the circle out of reach")
        elif circle_sigma(plant, ctx, arm, q, radius) < 0.5 * need:
            tried.append(f"{source}: sigma_min(J) = {circle_sigma(plant, ctx, arm, q, radius):.3g} on the circle")
        elif null_gravity(plant, ctx, arm, q) > Q0_NULL_GRAVITY:
            tried.append(f"{source}: gravity in the task's null space {null_gravity(plant, ctx, arm, q):.3g}")
        else:
            return Q0Choice(q, source, s, reach)
    if search:
        found = search_q0(plant, arm, radius)
        if found is not None and found[1] >= Q0_SIGMA_FACTOR * min_sigma_J:
            return Q0Choice(found[0], "the search inside the joint limits", found[1], reach)
        tried.append("the search inside the joint limits: " + ("no sample" if found is None else f"{found[1]:.3g}"))
    raise RobotConfigError(
        f"robot.q0: no initial configuration given and none found with sigma_min(J) >= {need:.3g} m/rad "
        f"(tried {'; '.join(tried)}); give robot.q0 ({arm.num_joints} joint values)"
    )


def check_given_q0(plant, arm: SpatialArmModel, q0, field: str = "robot.q0") -> Q0Choice:
    """A ``q0`` the user gave: used as given when finite and inside the joint limits (one
    warning line when ``sigma_min(J(q0)) < Q0_RELATIVE_SIGMA reach``; the guard stops a run
    that reaches a singularity).

    Raises:
        RobotConfigError: a wrong length, a non-finite value, a value outside the limits
            (naming the joint).
    """
    q0 = np.asarray(q0, dtype=float)
    n = arm.num_joints
    if q0.shape != (n,):
        raise RobotConfigError(f"{field}: expected {n} entries (one per driven joint), got {q0.size}")
    bad = [i for i in range(n) if not np.isfinite(q0[i])]
    if bad:
        raise RobotConfigError(
            f"{field}: expected finite joint values, got {q0[bad[0]]} for '{arm.joints[bad[0]].name()}'"
        )
    for i, j in enumerate(arm.joints):
        if not arm.q_lower[i] <= q0[i] <= arm.q_upper[i]:
            raise RobotConfigError(
                f"{field}: joint '{j.name()}' = {q0[i]:g} is outside its limits "
                f"[{arm.q_lower[i]:g}, {arm.q_upper[i]:g}]"
            )
    ctx = plant.CreateDefaultContext()
    reach = arm_reach(plant, arm, ctx)
    s = _sigma_min(plant, ctx, arm.joints, arm.end_effector_frame, arm.p_EP, arm.task_axes, q0)
    if s < Q0_RELATIVE_SIGMA * reach:
        LOG.warning(
            "%s: poorly conditioned, sigma_min(J)/reach = %.3g < %g (used as given; the guard stops a run that "
            "reaches a singularity)",
            field,
            s / reach if reach > 0 else 0.0,
            Q0_RELATIVE_SIGMA,
        )
    return Q0Choice(q0, field, s, reach)


def load_arm(
    plant: MultibodyPlant,
    urdf: str | Path,
    end_effector_frame: str,
    *,
    joints: Sequence[str] | None = None,
    fixed_joints: Sequence[str] = (),
    p_EP: Sequence[float] = (0.0, 0.0, 0.0),
    task_axes: Sequence[int] = (0, 1, 2),
    viscous_friction: Sequence[float] | None = None,
    rotor_inertia: float | Sequence[float] = 0.0,
    gear_ratio: float = 1.0,
    q0: Sequence[float] | None = None,
    variant: str | None = None,
) -> SpatialArmModel:
    """Adds the arm of ``urdf`` to the un-finalized ``plant`` (module docstring). The presets
    of :mod:`safl.models.robots.arms` are calls of this function with their drive data.

    Args:
        plant: an un-finalized ``MultibodyPlant``.
        urdf: a file path or a ``package://`` URL.
        end_effector_frame: the link carrying the task point ``P``.
        joints: the driven joints, base to tip, as a check (``None``: the movable joints on
            the path, which they must equal).
        fixed_joints: joints welded at position 0 besides the off-chain and mimic ones (e.g.
            a locked wrist: the chain then ends its movable part before them).
        p_EP: ``P`` in that link's frame [m], shape ``(3,)``.
        task_axes: world axes of the task coordinates.
        viscous_friction: joint damping set on the plant [N m s/rad], one per driven joint
            (``None``: the file's ``damping=``).
        rotor_inertia: rotor inertia ``rho`` per driven joint [kg m^2] (a scalar for every
            joint, or ``(n,)``); with ``gear_ratio`` G the reflected inertia ``rho G^2``
            lands on the diagonal of ``M``; 0: the file's dynamics as shipped.
        gear_ratio: ``G`` of every drive (1: ``rotor_inertia`` is the reflected inertia).
        q0: nominal configuration [rad], one per driven joint (``None``: left empty;
            :func:`choose_q0` picks one once the plant is finalized).
        variant: the model's registry name (default: the file's stem).

    Raises:
        RobotConfigError: one line naming the field (module docstring).
    """
    if not isinstance(plant, MultibodyPlant):
        raise TypeError(f"plant: expected a MultibodyPlant, got {type(plant).__name__}")
    if plant.is_finalized():
        raise ValueError("plant: must not be finalized yet (call before plant.Finalize())")
    path = resolve_urdf(urdf)
    raw = path.read_text(encoding="utf-8", errors="replace")
    tree = urdf_tree(raw, f"robot.urdf: {path.name}")
    check_inertials(re.sub(r"<!--.*?-->", "", raw, flags=re.S), path.name)
    names = {j.name for j in tree.joints}
    for name in fixed_joints:
        if name not in names:
            raise RobotConfigError(f"fixed_joints: no joint '{name}' in {path.name}")
    locked = set(fixed_joints)
    driven = [j for j in _check_chain(tree, end_effector_frame, path.name) if j.name not in locked]
    if not driven:
        raise RobotConfigError(f"fixed_joints: every movable joint on the path to '{end_effector_frame}' is welded")
    if joints is not None and list(joints) != [j.name for j in driven]:
        raise RobotConfigError(
            f"joints: expected the movable joints on the path to '{end_effector_frame}', base to tip: "
            f"{[j.name for j in driven]}, got {list(joints)}"
        )
    driven_names = {j.name for j in driven}
    weld = [j.name for j in tree.joints if j.type in MOVABLE and j.name not in driven_names]
    text, with_friction = edited_text(raw, path.parent, weld)
    if with_friction and str(path) not in _FRICTION_REPORTED:  # once per file and process
        _FRICTION_REPORTED.add(str(path))
        LOG.warning(
            "%s: Drake does not model the friction= attribute of %d joints (%s); ignored (Coulomb friction is "
            "the opt-in fault faults.coulomb_Nm)",
            path.name,
            len(with_friction),
            ", ".join(with_friction),
        )
    n = len(driven)
    rho = np.asarray(rotor_inertia, dtype=float)
    rho = np.full(n, float(rho)) if rho.ndim == 0 else rho
    if rho.shape != (n,) or not np.all(np.isfinite(rho)) or np.any(rho < 0):
        raise RobotConfigError(
            f"rotor_inertia: expected one value >= 0 kg m^2 or {n} (one per driven joint), got {rotor_inertia!r}"
        )
    if viscous_friction is not None:
        viscous_friction = np.asarray(viscous_friction, dtype=float)
        if viscous_friction.shape != (n,) or not np.all(np.isfinite(viscous_friction) & (viscous_friction >= 0)):
            raise RobotConfigError(f"viscous_friction: expected {n} values >= 0 N m s/rad, got {viscous_friction}")
    if q0 is not None and len(q0) not in (0, n):
        raise RobotConfigError(f"q0: expected {n} entries (one per driven joint), got {len(q0)}")
    if not (np.isfinite(gear_ratio) and gear_ratio > 0):
        raise RobotConfigError(f"gear_ratio: expected a finite value > 0, got {gear_ratio}")
    parser = Parser(plant)
    pm = package_map()
    for pkg in pm.GetPackageNames():
        if not parser.package_map().Contains(pkg):
            parser.package_map().Add(pkg, pm.GetPath(pkg))
    parser.SetAutoRenaming(True)
    (instance,) = parser.AddModelsFromString(text, "urdf")
    if tree.root != "world":
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(tree.root, instance))
    efforts = urdf_effort_limits(text)
    joints = []
    for k, (j, r) in enumerate(zip(driven, rho)):
        joint = plant.GetJointByName(j.name, instance)
        if viscous_friction is not None:
            joint.set_default_damping(float(viscous_friction[k]))
        act = plant.AddJointActuator(f"{j.name}_actuator", joint)
        act.set_default_rotor_inertia(float(r))
        act.set_default_gear_ratio(float(gear_ratio))
        joints.append(joint)
    lower = np.array([j.position_lower_limits()[0] for j in joints])
    upper = np.array([j.position_upper_limits()[0] for j in joints])
    return SpatialArmModel(
        variant=variant or path.stem,
        model_instance=instance,
        joints=joints,
        end_effector_frame=plant.GetFrameByName(end_effector_frame, instance),
        p_EP=np.asarray(p_EP, dtype=float).reshape(3),
        task_axes=tuple(int(a) for a in task_axes),
        q_lower=lower,
        q_upper=upper,
        q0=np.asarray(q0 if q0 is not None else (), dtype=float),
        effort_limits=np.array([efforts.get(j.name(), np.inf) for j in joints]),
        viscous_friction=np.array([j.default_damping() for j in joints]),
        rotor_inertia=rho,
        gear_ratio=np.full(n, float(gear_ratio)),
    )


def q0_candidates(urdf: str | Path, arm: SpatialArmModel) -> list[tuple[np.ndarray, str]]:
    """The SRDF's named states (complete for the driven joints) then the middle of the
    joint limits (infinite limits count as +-pi), as ``(q, source)``."""
    names = [j.name() for j in arm.joints]
    out = []
    for state, values in srdf_states(resolve_urdf(urdf)):
        if all(nm in values for nm in names):
            out.append((np.array([values[nm] for nm in names]), f"SRDF state '{state}'"))
    lo = np.where(np.isfinite(arm.q_lower), arm.q_lower, -np.pi)
    hi = np.where(np.isfinite(arm.q_upper), arm.q_upper, np.pi)
    out.append((0.5 * (lo + hi), "the middle of the joint limits"))
    return out
