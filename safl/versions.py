"""Installed versions of safl and of the libraries whose results it records."""

from __future__ import annotations

from importlib import metadata


def drake_version() -> str:
    """Version of the installed ``drake`` distribution (``"unknown"`` for a source build;
    pydrake has no ``__version__``)."""
    try:
        return metadata.version("drake")
    except metadata.PackageNotFoundError:  # pragma: no cover - source builds
        return "unknown"


def versions() -> dict:
    """``{"safl", "drake", "numpy"}`` versions, as recorded in every log and table."""
    import numpy as np

    import safl

    return {"safl": safl.__version__, "drake": drake_version(), "numpy": np.__version__}
