"""Old import paths of safl 0.1.0, still importable with a one-line ``FutureWarning``.

safl 0.2 grouped its modules into subpackages (docs/design.md has the map). A module that a
user's code may import by its old name is an alias here: importing it warns once, naming the
new path(s), and gives a module that holds the names of the new ones. Standard library only.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings

#: old module -> the new modules whose public names it holds (the first is "its" new path)
MOVED: dict[str, tuple[str, ...]] = {
    "safl.systems.config": (
        "safl.models.scenarios.schema",
        "safl.systems.control.config",
        "safl.systems.sim_to_real.config",
        "safl.systems.checks",
    ),
    "safl.systems.fuzzy": ("safl.systems.control.fuzzy",),
    "safl.systems.projection": ("safl.systems.control.projection",),
    "safl.systems.laws": ("safl.systems.control.laws",),
    "safl.systems.uncertain": ("safl.systems.control.uncertain",),
    "safl.systems.redundant": ("safl.systems.control.redundant",),
    "safl.systems.subtasks": ("safl.systems.control.subtasks",),
    "safl.systems.compensators": ("safl.systems.control.compensators",),
    "safl.systems.controller": ("safl.systems.control.controller", "safl.systems.tasks.kinematics"),
    "safl.systems.sampled": ("safl.systems.control.sampled",),
    "safl.systems.factory": ("safl.systems.control.factory",),
    "safl.systems.plans": ("safl.systems.control.plans",),
    "safl.systems.ports": ("safl.systems.control.ports",),
    "safl.systems.comparison": ("safl.systems.control.baselines",),
    "safl.systems.kernels": ("safl.systems.control.kernels",),
    "safl.systems.kernels.fuzzy": ("safl.systems.control.kernels.fuzzy",),
    "safl.systems.kernels.kinematics": ("safl.systems.control.kernels.kinematics",),
    "safl.systems.kernels.laws": ("safl.systems.control.kernels.laws",),
    "safl.systems.kernels.steps": ("safl.systems.control.kernels.steps",),
    "safl.systems.kinematics": ("safl.systems.tasks.kinematics", "safl.systems.tasks.chain_structure"),
    "safl.systems.serial_chain": ("safl.systems.tasks.serial_chain",),
    "safl.systems.pose": ("safl.systems.tasks.pose",),
    "safl.systems.trajectories": ("safl.systems.tasks.trajectories",),
    "safl.systems.pose_trajectories": ("safl.systems.tasks.pose_trajectories",),
    "safl.systems.sensors": ("safl.systems.sim_to_real.sensors",),
    "safl.systems.faults": ("safl.systems.sim_to_real.faults",),
    "safl.systems.effort": ("safl.systems.monitors.effort",),
    "safl.systems.panda_lcm": ("safl.systems.robot_interface.lcm",),
    "safl.systems.panda_drive": ("safl.systems.robot_interface.drive", "safl.robot_runs"),
    "safl.systems.panda_station": (
        "safl.systems.robot_interface.station",
        "safl.systems.robot_interface.realtime",
        "safl.robot_runs",
    ),
    "safl.systems.robot_interface_config": ("safl.systems.robot_interface.config",),
    "safl.systems.mujoco_plant": ("safl.systems.engines.mujoco_plant",),
    "safl.models.mujoco_model": ("safl.systems.engines.mujoco_model",),
    "safl.models.robot": ("safl.models.robots.registry", "safl.models.robots.planar", "safl.models.robots.model"),
    "safl.models.arms": ("safl.models.robots.arms", "safl.models.robots.model", "safl.models.robots.urdf"),
    "safl.models.urdf_arm": ("safl.models.robots.urdf",),
    "safl.models.gain_rules": ("safl.models.robots.gain_rules",),
    "safl.models.own_arm": ("safl.models.scenarios.own_arm",),
    "safl.models.scenario": ("safl.models.scenarios.io",),
    "safl.models.validation": ("safl.models.scenarios.validation", "safl.systems.checks"),
    "safl.analysis.simulation": (
        "safl.analysis.runs.simulation",
        "safl.models.assembly.closed_loop",
        "safl.models.assembly.controller_side",
        "safl.systems.monitors.guard",
    ),
    "safl.analysis.metrics": ("safl.analysis.runs.metrics",),
    "safl.analysis.excitation": ("safl.analysis.runs.excitation",),
    "safl.analysis.report": ("safl.analysis.runs.report",),
    "safl.analysis.montecarlo": ("safl.analysis.runs.montecarlo",),
    "safl.analysis.robot_run": ("safl.analysis.runs.robot_run", "safl.robot_runs"),
    "safl.analysis.lyapunov": ("safl.analysis.bounds.lyapunov",),
    "safl.analysis.pose_lyapunov": ("safl.analysis.bounds.pose_lyapunov",),
    "safl.analysis.uub": ("safl.analysis.bounds.uub",),
    "safl.analysis.uub_tight": ("safl.analysis.bounds.uub_tight",),
    "safl.analysis.certificate": ("safl.analysis.bounds.certificate",),
    "safl.analysis.subtask_bound": ("safl.analysis.bounds.subtask_bound",),
    "safl.analysis.error_dynamics": ("safl.analysis.bounds.error_dynamics",),
    "safl.analysis.ideal_network": ("safl.analysis.bounds.ideal_network",),
    "safl.analysis.model_facts": ("safl.analysis.bounds.model_facts",),
    "safl.analysis.reproduce": ("safl.analysis.studies.reproduce",),
    "safl.analysis.paper_orderings": ("safl.analysis.studies.paper_orderings",),
    "safl.analysis.effort_matching": ("safl.analysis.studies.effort_matching",),
    "safl.analysis.linearization": ("safl.analysis.studies.linearization",),
    "safl.analysis.plots": ("safl.analysis.views.plots",),
    "safl.analysis.visualize": ("safl.analysis.views.visualize",),
}


def warn_moved(old: str, stacklevel: int = 3) -> None:
    """The one-line ``FutureWarning`` of an old path."""
    new = MOVED[old]
    also = f" (and {', '.join(new[1:])})" if len(new) > 1 else ""
    warnings.warn(f"{old} moved to {new[0]}{also}; import it from there", FutureWarning, stacklevel=stacklevel)


def alias_module(old: str) -> types.ModuleType:
    """A module named ``old`` holding every public name of its new modules (the first wins)."""
    module = types.ModuleType(old, f"Moved: {', '.join(MOVED[old])} (safl._moved).")
    for name in reversed(MOVED[old]):
        new = importlib.import_module(name)
        module.__dict__.update({k: v for k, v in vars(new).items() if not k.startswith("__")})
    return module


class _Loader(importlib.abc.Loader):
    def create_module(self, spec):
        warn_moved(spec.name, stacklevel=6)
        return alias_module(spec.name)

    def exec_module(self, module):
        pass


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.machinery.ModuleSpec(fullname, _Loader())
        return None


def install() -> None:
    """Puts the finder of the old paths on ``sys.meta_path`` (once; after the real finders, so
    an existing module always wins)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
