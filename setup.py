"""The package list of safl, found rather than listed: one distribution, import name ``safl``,
whose subpackages are the top-level folders ``systems/``, ``models/`` and ``analysis/`` (and
every package below them, at its ``safl.`` name). Everything else is in pyproject.toml."""

from setuptools import find_packages, setup

#: import name -> folder of the checkout
FOLDERS = {"safl": "safl", "safl.systems": "systems", "safl.models": "models", "safl.analysis": "analysis"}


def packages() -> list[str]:
    """Every package under the mapped folders, by its import name."""
    found = []
    for name, folder in FOLDERS.items():
        found.append(name)
        found += [f"{name}.{sub}" for sub in find_packages(where=folder)]
    return found


setup(packages=packages(), package_dir=FOLDERS)
