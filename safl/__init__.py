"""safl: self-adjusting adaptive fuzzy logic task-space control on Drake.

Subpackages (docs/design.md has the module map and the layers):

- :mod:`safl.systems`: the LeafSystems and their math (``control/``, ``tasks/``,
  ``sim_to_real/``, ``monitors/``, ``robot_interface/``, ``engines/``);
- :mod:`safl.models`: robots, scenarios and the one builder of a run (``robots/``,
  ``scenarios/``, ``assembly/``);
- :mod:`safl.analysis`: runs, metrics, bounds, studies and views (``runs/``, ``bounds/``,
  ``studies/``, ``views/``);
- this package's modules: the command line (``cli``, ``robot_cli``, ``robot_runs``) and
  utilities any layer may use (``exit_codes``, ``interrupts``, ``jsonio``, ``versions``).

The names most users need are importable from here, loaded on first use (importing ``safl``
itself loads no pydrake): :data:`PUBLIC` lists them with their modules.
"""

from __future__ import annotations

import importlib

from safl import _moved

__version__ = "0.1.0"

#: public name -> the module that defines it (``from safl import make_task_space_controller``)
PUBLIC = {
    "make_task_space_controller": "safl.systems.control.factory",
    "TaskSpaceController": "safl.systems.control.controller",
    "SampledTaskSpaceController": "safl.systems.control.sampled",
    "connect_task_space_controller": "safl.systems.closed_loop",
    "AflConfig": "safl.systems.control.config",
    "PaperTrajectory": "safl.systems.tasks.trajectories",
    "CircleTrajectory": "safl.systems.tasks.trajectories",
    "ConfigError": "safl.systems.checks",
    "load_arm": "safl.models.robots.urdf",
    "add_robot": "safl.models.robots.registry",
    "add_planar_arm": "safl.models.robots.planar",
    "register_robot": "safl.models.robots.registry",
    "Scenario": "safl.models.scenarios.schema",
    "load_scenario": "safl.models.scenarios.io",
    "dump_scenario": "safl.models.scenarios.io",
    "build_closed_loop": "safl.models.assembly.closed_loop",
    "build_controller_side": "safl.models.assembly.controller_side",
    "build_plant_side": "safl.models.assembly.plant_side",
    "simulate": "safl.analysis.runs.simulation",
    "compute_metrics": "safl.analysis.runs.metrics",
}

_moved.install()


def __getattr__(name: str):
    """PEP 562: the public names, imported on first use."""
    module = PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'safl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *PUBLIC})
