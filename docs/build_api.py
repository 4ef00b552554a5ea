"""Builds safl's API reference (HTML) from the docstrings with pdoc.

``python docs/build_api.py [OUT_DIR]`` (default ``docs/api``, which git ignores) writes one
page per module of ``safl``, ``safl.systems``, ``safl.models`` and ``safl.analysis``.
The three subpackages live in their own folders (``systems/``, ``models/``,
``analysis/``), outside ``safl/``, so pdoc is given each package explicitly: walking
``safl`` alone would not find them. Docstrings are Google style with reStructuredText
roles and ``.. math::`` blocks (rendered by MathJax with ``math=True``).

:func:`build` returns the warnings pdoc emitted; ``tests/test_docs.py`` fails on any.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

#: the packages whose modules make up the reference (each walked by pdoc)
PACKAGES = ("safl", "safl.systems", "safl.models", "safl.analysis")

#: docstring format of the code base (pdoc converts the rST roles and sections first)
DOCFORMAT = "google"


def build(out_dir: Path | str) -> list[str]:
    """Renders the reference into ``out_dir``; returns pdoc's warnings, one string each."""
    import pdoc
    import pdoc.render

    out_dir = Path(out_dir)
    pdoc.render.configure(docformat=DOCFORMAT, math=True, show_source=False, footer_text="safl API reference")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*PACKAGES, output_directory=out_dir)
    return [f"{w.category.__name__}: {w.message}" for w in caught]


def main(argv: list[str] | None = None) -> int:
    """Command line: ``build_api.py [OUT_DIR]``; prints the warnings, exit code 1 if any."""
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent / "api"
    found = build(out)
    for w in found:
        print(w, file=sys.stderr)
    print(f"wrote {out} ({len(list(out.rglob('*.html')))} pages, {len(found)} warnings)")
    return 1 if found else 0


if __name__ == "__main__":
    raise SystemExit(main())
