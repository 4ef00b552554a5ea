"""Rewrites the README's marked code blocks from the functions they show.

A block is marked ``<!-- example: examples/FILE.py FUNCTION -->`` followed by a fenced
Python block; the block becomes the function's source, character for character (the test
``tests/test_examples.py::test_readme_snippet_is_the_example_code`` checks the same).
Run after reformatting or editing an example: ``python tools/regen_readme.py``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARK = re.compile(r"(<!-- example: (\S+) (\w+) -->\n```python\n)(.*?)(```)", re.S)


def function_source(path: Path, name: str) -> str:
    """The source lines of the top-level function ``name`` in ``path`` (decorators excluded)."""
    text = path.read_text()
    for node in ast.parse(text).body:
        if isinstance(node, ast.FunctionDef) and node.name == name:
            lines = text.splitlines(keepends=True)
            return "".join(lines[node.lineno - 1 : node.end_lineno])
    raise SystemExit(f"{path}: no top-level function {name!r}")


def main() -> None:
    readme = ROOT / "README.md"
    text = readme.read_text()
    new = MARK.sub(lambda m: m.group(1) + function_source(ROOT / m.group(2), m.group(3)) + m.group(5), text)
    if new != text:
        readme.write_text(new)
        print("README.md: code blocks regenerated")
    else:
        print("README.md: code blocks up to date")


if __name__ == "__main__":
    main()
