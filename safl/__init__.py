"""safl: self-adjusting adaptive fuzzy logic task-space control on Drake.

Subpackages: :mod:`safl.systems` (LeafSystems, fuzzy network), :mod:`safl.models`
(robot models, scenarios), :mod:`safl.analysis` (metrics, Lyapunov checks, plots).
"""

__version__ = "0.1.0"
