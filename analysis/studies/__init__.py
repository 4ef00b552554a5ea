"""Studies: the paper reproduction (Table II, Figs. 2-7, the orderings), effort matching,
linearization, and the named studies beyond the paper.
"""


def __getattr__(name: str):
    """The names of the old module ``safl.analysis.studies`` (now :mod:`.named`), with a ``FutureWarning``."""
    import importlib
    import warnings

    named = importlib.import_module("safl.analysis.studies.named")
    if name.startswith("__") or not hasattr(named, name):
        raise AttributeError(f"module 'safl.analysis.studies' has no attribute {name!r}")
    warnings.warn(
        f"safl.analysis.studies.{name} moved to safl.analysis.studies.named; import it from there",
        FutureWarning,
        stacklevel=2,
    )
    value = globals()[name] = getattr(named, name)
    return value
