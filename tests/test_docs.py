"""The documentation: the API reference builds without warnings, every public name has a
docstring, every relative link and code reference in the Markdown pages resolves, the
design figure and the extension examples are reproduced from their scripts, and nothing
refers to notes outside the repository.

Each checker is a plain function run twice: on the repository (must find nothing) and on a
small synthetic input with one planted fault (must find exactly it), so a checker that
finds nothing because it looks at nothing fails.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import pkgutil
import re
import runpy
import subprocess
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PACKAGES = ("safl", "safl.systems", "safl.models", "safl.analysis")
#: folder of each package's source (the subpackages live outside ``safl/``)
PACKAGE_DIRS = {"safl": "safl", "systems": "safl.systems", "models": "safl.models", "analysis": "safl.analysis"}


def _load_script(name: str) -> dict:
    return runpy.run_path(str(DOCS / name), run_name=f"docs_{Path(name).stem}")


def all_modules() -> list[types.ModuleType]:
    """Every module of the four packages (the packages themselves included)."""
    out = []
    for name in PACKAGES:
        pkg = importlib.import_module(name)
        out.append(pkg)
        out += [importlib.import_module(f"{name}.{m.name}") for m in pkgutil.iter_modules(pkg.__path__)]
    return out


# ====================================================================== (a) pdoc
@pytest.mark.slow  # 11 s (pdoc over every module); the docstring and reference checks below run by default
def test_api_reference_builds_without_warnings(tmp_path):
    """Built in a fresh interpreter, as a user (and CI) builds it: in a process that has
    already imported the subpackages, pdoc would find them twice (through ``safl`` and as
    the explicit specs of :data:`PACKAGES`) and warn about the repetition."""
    import subprocess

    script = Path(__file__).resolve().parents[1] / "docs" / "build_api.py"
    proc = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "api")], capture_output=True, text=True, timeout=300
    )
    found = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 0 and found == [], "pdoc warnings:\n" + "\n".join(found)
    pages = {p.relative_to(tmp_path / "api").as_posix() for p in (tmp_path / "api").rglob("*.html")}
    # one page per module: the subpackages (outside safl/) are in the reference too
    expected = {m.__name__.replace(".", "/") + ".html" for m in all_modules()}
    assert expected <= pages, sorted(expected - pages)
    law_page = (tmp_path / "api" / "safl" / "systems" / "control" / "laws.html").read_text(encoding="utf-8")
    assert "TaskLaw" in law_page and "task_space_torque" in law_page


def test_pdoc_warnings_are_caught(tmp_path, monkeypatch):
    """Negative control of the build check: a module with an unparsable annotation makes
    pdoc warn, and :func:`build` returns the warning."""
    pkg = tmp_path / "brokendoc"
    pkg.mkdir()
    (pkg / "__init__.py").write_text('"""A package."""\n\ndef f(x: "list[int") -> None:\n    """Doc."""\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    ns = _load_script("build_api.py")
    monkeypatch.setitem(ns["build"].__globals__, "PACKAGES", ("brokendoc",))
    found = ns["build"](tmp_path / "out")
    assert any("brokendoc.f" in w for w in found), found


# ====================================================================== (b) docstrings
def _own_functions(cls: type, module: str):
    for name, value in vars(cls).items():
        if name.startswith("_"):
            continue
        f = value.fget if isinstance(value, property) else getattr(value, "__func__", value)
        if inspect.isfunction(f) and f.__module__ == module:
            yield name, f


def _documented_by_comment(lines: list[str], node: ast.stmt, next_node: ast.stmt | None) -> bool:
    """A module-level constant is documented by a string right after it (pdoc's form), a
    ``#:`` comment on the line above, or a comment on its own line."""
    after = (
        isinstance(next_node, ast.Expr)
        and isinstance(next_node.value, ast.Constant)
        and isinstance(next_node.value.value, str)
    )
    above = node.lineno >= 2 and lines[node.lineno - 2].strip().startswith("#:")
    trailing = "#" in lines[node.lineno - 1]
    return after or above or trailing


def undocumented_names(modules) -> list[str]:
    """Public names without a docstring: each module, every class, function, method and
    property defined in it (not imported), and every public module-level constant (which
    needs a ``#:`` or trailing comment, or a string after it). Dataclass fields are
    documented in their class's ``Attributes:`` section and not checked here."""
    missing = []
    for mod in modules:
        name = mod.__name__
        if not (mod.__doc__ or "").strip():
            missing.append(name)
        seen = set()
        for attr, obj in vars(mod).items():
            if attr.startswith("_") or id(obj) in seen:
                continue
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and getattr(obj, "__module__", None) == name:
                seen.add(id(obj))
                if not (obj.__doc__ or "").strip():
                    missing.append(f"{name}.{attr}")
                if inspect.isclass(obj):
                    missing += [
                        f"{name}.{attr}.{k}" for k, f in _own_functions(obj, name) if not (f.__doc__ or "").strip()
                    ]
        source = inspect.getsource(mod)
        lines = source.splitlines()
        body = ast.parse(source).body
        for i, node in enumerate(body):
            if not isinstance(node, (ast.Assign, ast.AnnAssign)):
                continue
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names = [t.id for t in targets if isinstance(t, ast.Name)]
            names += [e.id for t in targets if isinstance(t, ast.Tuple) for e in t.elts if isinstance(e, ast.Name)]
            public = [n for n in names if not n.startswith("_")]
            if public and not _documented_by_comment(lines, node, body[i + 1] if i + 1 < len(body) else None):
                missing.append(f"{name}.{','.join(public)}")
    return sorted(set(missing))


def test_every_public_name_has_a_docstring():
    missing = undocumented_names(all_modules())
    assert missing == [], f"{len(missing)} public names without a docstring:\n" + "\n".join(missing)


def test_docstring_check_finds_a_planted_gap(tmp_path, monkeypatch):
    """Negative control: an undocumented function, method, property and constant of a
    synthetic module are each reported; an imported name and a private one are not."""
    (tmp_path / "planted.py").write_text(
        '"""Module doc."""\nfrom math import sqrt\n\nLIMIT = 3\n\n#: documented\nOK = 4\n\n'
        "def bare():\n    pass\n\ndef _private():\n    pass\n\n"
        'class Thing:\n    """Doc."""\n\n    def method(self):\n        pass\n\n'
        '    @property\n    def size(self):\n        return 1\n\n    def fine(self):\n        """Doc."""\n'
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("planted")
    assert undocumented_names([mod]) == ["planted.LIMIT", "planted.Thing.method", "planted.Thing.size", "planted.bare"]


# ====================================================================== cross references
ROLE = re.compile(r"(?::py)?:(?:mod|func|data|const|class|meth|attr|exc|obj):`~?(safl\.[^`]+?)(?:\(\))?`")


def _resolves(path: str) -> bool:
    parts = path.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for p in parts[i:]:
            if dataclasses.is_dataclass(obj) and p in {f.name for f in dataclasses.fields(obj)}:
                return True
            if not hasattr(obj, p):
                return False
            obj = getattr(obj, p)
        return True
    return False


def broken_docstring_references(modules) -> list[str]:
    """``:role:`safl.x.y``` references in docstrings that name nothing (a moved or renamed
    object; pdoc would render them as plain text without a link)."""
    bad = []
    for mod in modules:
        docs = [(mod.__name__, mod.__doc__ or "")]
        for attr, obj in vars(mod).items():
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and getattr(obj, "__module__", None) == mod.__name__:
                docs.append((f"{mod.__name__}.{attr}", obj.__doc__ or ""))
                if inspect.isclass(obj):
                    docs += [
                        (f"{mod.__name__}.{attr}.{k}", f.__doc__ or "") for k, f in _own_functions(obj, mod.__name__)
                    ]
        bad += [
            f"{where}: {m.group(1)}" for where, doc in docs for m in ROLE.finditer(doc) if not _resolves(m.group(1))
        ]
    return sorted(set(bad))


def test_docstring_references_resolve():
    bad = broken_docstring_references(all_modules())
    assert bad == [], "\n".join(bad)


def test_reference_check_finds_a_moved_name():
    mod = types.ModuleType(
        "planted_refs",
        "See :func:`safl.systems.control.laws.task_space_torque` and :func:`~safl.systems.closed_loop.simulate`.",
    )
    assert broken_docstring_references([mod]) == ["planted_refs: safl.systems.closed_loop.simulate"]


# ====================================================================== (c) links and code references
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
CODE = re.compile(r"`((?:[\w.-]+/)*[\w.-]+\.(?:py|md|yaml|urdf|ipynb|svg|png|toml))(?:(::|:)([\w.]+))?`")


def markdown_files(root: Path = ROOT) -> list[Path]:
    """``README.md`` and every page of ``docs/``."""
    return [root / "README.md"] + sorted((root / "docs").glob("*.md"))


def broken_links(files, root: Path = ROOT) -> list[str]:
    """Relative Markdown links (``[text](path#anchor)``) whose file does not exist."""
    bad = []
    for md in files:
        for target in LINK.findall(md.read_text(encoding="utf-8")):
            if re.match(r"^[a-z]+:", target) or target.startswith("#"):
                continue  # http:, https:, mailto:, an anchor on the same page
            path = target.split("#", 1)[0]
            if not (md.parent / path).exists():
                bad.append(f"{md.relative_to(root)}: {target}")
    return bad


def _module_for(path: str) -> str | None:
    first, *rest = path[:-3].split("/")
    if first in PACKAGE_DIRS and rest:
        name = PACKAGE_DIRS[first] + "." + ".".join(rest)
        return name[: -len(".__init__")] if name.endswith(".__init__") else name
    return None


def _ast_has(tree: ast.Module, qualname: str) -> bool:
    scope = tree.body
    for part in qualname.split("."):
        found = None
        for node in scope:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)) and node.name == part:
                found = node
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                if any(isinstance(t, ast.Name) and t.id == part for t in targets):
                    found = node
        if found is None:
            return False
        scope = getattr(found, "body", [])
    return True


def _output_folders(root: Path) -> tuple[str, ...]:
    """Folders that ``.gitignore`` lists (``results/``, ``docs/api/``): generated outputs."""
    ignore = root / ".gitignore"
    lines = ignore.read_text(encoding="utf-8").splitlines() if ignore.exists() else []
    return tuple(line.strip().lstrip("/") for line in lines if line.strip().endswith("/") and "*" not in line)


def broken_code_references(files, root: Path = ROOT) -> list[str]:
    """Backticked file paths (``systems/control/laws.py``) that do not exist, and ``file.py:name``
    / ``tests/test_x.py::test_name`` references whose object is not in that file. A bare
    file name (``log.npz``) and a path in an ignored output folder (``results/index.md``)
    name what a command writes, not a source, and are not checked."""
    bad = []
    outputs = _output_folders(root)
    for md in files:
        for path, sep, name in CODE.findall(md.read_text(encoding="utf-8")):
            if ("/" not in path and not (root / path).exists()) or path.startswith(outputs):
                continue
            where = f"{md.relative_to(root)}: `{path}{sep}{name}`"
            if not (root / path).exists():
                bad.append(where)
                continue
            if not name:
                continue
            module = _module_for(path)
            if module is not None and sep == ":":
                ok = _resolves(f"{module}.{name}")
            else:
                ok = _ast_has(ast.parse((root / path).read_text(encoding="utf-8")), name)
            if not ok:
                bad.append(where)
    return bad


def test_markdown_links_point_to_existing_files():
    files = markdown_files()
    assert len(files) >= 6, files  # README + index, paper-to-code, design, extending, corrections, pitfalls
    bad = broken_links(files)
    assert bad == [], "\n".join(bad)


def test_markdown_code_references_resolve():
    bad = broken_code_references(markdown_files())
    assert bad == [], "\n".join(bad)


def test_paper_to_code_map_names_every_equation():
    """Every equation safl uses has a row: (2), (4)-(18), (20)-(48), (50), (52)-(70)."""
    text = (DOCS / "paper-to-code.md").read_text(encoding="utf-8")
    rows = set()
    for line in text.splitlines():
        m = re.match(r"^\|\s*\(([\d]+)\)(?:[–-]\((\d+)\))?\s*\|", line)
        if m:
            lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
            rows.update(range(lo, hi + 1))
    wanted = {2, 50} | set(range(4, 19)) | set(range(20, 49)) | set(range(52, 71))
    assert wanted - rows == set(), sorted(wanted - rows)
    # each row of the map names code and a test
    assert len(re.findall(r"`tests/test_\w+\.py::test_\w+`", text)) >= 40


def test_link_and_reference_checks_find_planted_faults(tmp_path):
    """Negative controls: a missing file, a missing anchor target file, a function that is
    not in its file and a test that does not exist are each reported."""
    (tmp_path / "docs").mkdir()
    (tmp_path / "systems" / "control").mkdir(parents=True)
    (tmp_path / "tests").mkdir()
    (tmp_path / "systems" / "control" / "laws.py").write_text("def real():\n    pass\n")
    (tmp_path / "tests" / "test_a.py").write_text("def test_one():\n    pass\n")
    (tmp_path / "README.md").write_text("[ok](docs/page.md) [web](https://example.org) [gone](docs/none.md#x)\n")
    (tmp_path / ".gitignore").write_text("results/\n*.pyc\n")
    (tmp_path / "docs" / "page.md").write_text(
        "[up](../README.md) `systems/control/laws.py` `tests/test_a.py::test_one` `tests/test_a.py::test_two` "
        "`tests/missing.py` `log.npz` `results/index.md`\n"
    )
    files = markdown_files(tmp_path)
    assert broken_links(files, tmp_path) == ["README.md: docs/none.md#x"]
    assert broken_code_references(files, tmp_path) == [
        "docs/page.md: `tests/test_a.py::test_two`",
        "docs/page.md: `tests/missing.py`",
    ]
    # a package file is resolved by import: a name that is not in safl.systems.control.laws fails
    (tmp_path / "docs" / "page.md").write_text(
        "`systems/control/laws.py:task_space_torque` `systems/control/laws.py:nothing`\n"
    )
    (tmp_path / "systems" / "control" / "laws.py").write_text("")
    assert broken_code_references(markdown_files(tmp_path), tmp_path) == [
        "docs/page.md: `systems/control/laws.py:nothing`"
    ]


# ====================================================================== (d) references outside
#: strings that name notes or folders outside the repository (split so this file passes)
FORBIDDEN = ("paper" + "-notes", "drake" + "-notes", "../" + "shared", "/work/" + "shared", "wt/" + "issues")


def repository_files(root: Path = ROOT) -> list[Path]:
    """Tracked and new (not ignored) files, by git; every file outside ``.venv`` without it."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
            cwd=root,
            capture_output=True,
            check=True,
        ).stdout.decode()
        return [root / p for p in out.split("\0") if p and (root / p).is_file()]
    except (OSError, subprocess.CalledProcessError):
        return [p for p in root.rglob("*") if p.is_file() and ".venv" not in p.parts and ".git" not in p.parts]


def outside_references(files, root: Path = ROOT) -> list[str]:
    """``file: string`` for every forbidden string in a text file."""
    bad = []
    for f in files:
        try:
            text = f.read_text(encoding="utf-8")
        except (UnicodeDecodeError, OSError):
            continue  # binary (figures)
        bad += [f"{f.relative_to(root)}: {s}" for s in FORBIDDEN if s in text]
    return bad


def test_nothing_refers_to_notes_outside_the_repository():
    files = repository_files()
    assert any(f.name == "test_docs.py" for f in files) and len(files) > 100
    bad = outside_references(files)
    assert bad == [], "\n".join(bad)


def test_outside_reference_check_finds_a_planted_one(tmp_path):
    (tmp_path / "a.md").write_text("see the " + "drake" + "-notes item 3\n")
    (tmp_path / "b.png").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    (tmp_path / "c.py").write_text("x = 1\n")
    files = [tmp_path / n for n in ("a.md", "b.png", "c.py")]
    assert outside_references(files, tmp_path) == ["a.md: " + "drake" + "-notes"]


# ====================================================================== figure and examples
def _svg_texts(path: Path) -> list[str]:
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    return ["".join(t.itertext()) for t in root.iter("{http://www.w3.org/2000/svg}text")]


def test_design_figure_is_what_the_script_draws(tmp_path):
    """``docs/make_figures.py`` redraws the data-flow figure; the committed SVG has the same
    text (labels compared, not bytes, so another matplotlib version does not fail it)."""
    ns = _load_script("make_figures.py")
    out = ns["draw_data_flow"](tmp_path / "data_flow.svg")
    drawn, committed = _svg_texts(out), _svg_texts(DOCS / "data_flow.svg")
    assert drawn == committed, "docs/data_flow.svg is stale: run python docs/make_figures.py"
    text = " ".join(committed)
    for label in ("Scenario", "build_closed_loop", "TaskSpaceController", "compute_metrics", "metrics.json"):
        assert label in text, label
    # control: a figure with one label changed is told apart
    ns["BOXES"]["metrics"] = ns["BOXES"]["metrics"][:4] + ("compute_metrics_v2",) + ns["BOXES"]["metrics"][5:]
    assert _svg_texts(ns["draw_data_flow"](tmp_path / "changed.svg")) != committed


def test_extending_examples_run():
    """The worked examples of docs/extending.md, executed (each asserts what it shows)."""
    ns = _load_script("examples_extending.py")
    report = ns["run_all"]()
    assert set(report) == {"law", "compensator", "robot", "registered arm", "trajectory", "scenario"}, report


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))
