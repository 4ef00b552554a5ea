"""The controller and its math: the fuzzy network (67)-(70), the projection, the task-space laws
(known (7)-(18), uncertain-Jacobian (36)-(43), redundant (52)-(62)), the compensators, the
continuous and the sampled controller ``LeafSystem``, the baselines of Table II, the controller
factory, and the compiled ``float`` twins (``kernels/``) chosen by ``plans.py``.
"""
