"""The house: the layers import downward only, every module is on the map, the front door is
light, a run validates once, old import paths still work, missing extras say what to install.

The import graph is read here from the source (every ``import`` and ``from ... import``,
module level and inside functions), independently of any tool outside the repository.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: folder -> import name, lowest layer first
LAYERS = {"systems": "safl.systems", "models": "safl.models", "analysis": "safl.analysis", "safl": "safl"}
RANK = {name: k for k, name in enumerate(LAYERS.values())}


def source_modules(root: Path = ROOT) -> dict[str, Path]:
    """Import name -> file of every module under the four folders."""
    mods = {}
    for folder, pkg in LAYERS.items():
        base = root / folder
        for dp, dn, fn in os.walk(base):
            dn[:] = [d for d in dn if d != "__pycache__"]
            for f in fn:
                if f.endswith(".py"):
                    rel = (Path(dp) / f).relative_to(base).with_suffix("")
                    parts = [p for p in rel.parts if p != "__init__"]
                    mods[".".join([pkg, *parts])] = Path(dp) / f
    return mods


def layer(module: str) -> int:
    for pkg in ("safl.systems", "safl.models", "safl.analysis"):
        if module == pkg or module.startswith(pkg + "."):
            return RANK[pkg]
    return RANK["safl"]


def import_edges(mods: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the safl modules it imports (anywhere in its text)."""

    def resolve(name):
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    edges = {}
    for m, path in mods.items():
        base = m if path.name == "__init__.py" else m.rpartition(".")[0]
        out = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mod = node.module or ""
                if node.level:
                    b = base
                    for _ in range(node.level - 1):
                        b = b.rpartition(".")[0]
                    mod = b + ("." + mod if mod else "")
                targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
            for t in targets:
                r = resolve(t) if t.startswith("safl") else None
                if r and r != m and not (m.startswith(r + ".") and r in LAYERS.values()):
                    out.add(r)
        edges[m] = out
    return edges


def layering_faults(edges: dict[str, set[str]]) -> tuple[list[list[str]], list[tuple[str, str]]]:
    """(circles, upward imports); a module of ``safl/`` importing nothing of safl is a utility
    any layer may use."""
    index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                sccs.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in edges:
        if v not in index:
            visit(v)
    leaf = {m for m in edges if layer(m) == RANK["safl"] and not edges[m]}
    up = sorted((a, b) for a in edges for b in edges[a] if b not in leaf and layer(b) > layer(a))
    return sccs, up


def test_layers_import_downward_with_no_circle():
    circles, upward = layering_faults(import_edges(source_modules()))
    assert circles == [] and upward == [], (circles, upward)


def test_layering_check_finds_a_planted_circle_and_an_upward_import(tmp_path):
    """Negative control: a systems module importing analysis (inside a function) and two
    models modules importing each other are reported."""
    for folder in LAYERS:
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "__init__.py").write_text("")
    (tmp_path / "systems" / "a.py").write_text("def f():\n    from safl.analysis import b\n")
    (tmp_path / "analysis" / "b.py").write_text("")
    (tmp_path / "models" / "c.py").write_text("from safl.models import d\n")
    (tmp_path / "models" / "d.py").write_text("from safl.models.c import x\n")
    circles, upward = layering_faults(import_edges(source_modules(tmp_path)))
    assert circles == [["safl.models.c", "safl.models.d"]]
    assert ("safl.systems.a", "safl.analysis.b") in upward and all(a == "safl.systems.a" for a, _ in upward)


def test_only_the_station_runner_imports_the_simulated_station():
    edges = import_edges(source_modules())
    users = sorted(m for m, out in edges.items() if "safl.systems.robot_interface.station" in out)
    assert users == ["safl.robot_runs"], users


def _design_map() -> str:
    text = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    return text[text.index("## Module map") : text.index("## The controller")]


def missing_from_map(mods: dict[str, Path], map_text: str, root: Path = ROOT) -> list[str]:
    """Modules the map does not name (``folder/module.py``), and subpackages whose folder
    (``folder/sub/``) it does not name."""
    named = set(re.findall(r"`([\w/.*]+)`", map_text))
    out = []
    for path in mods.values():
        rel = path.relative_to(root).as_posix()
        if rel.endswith("__init__.py"):
            folder = rel[: -len("__init__.py")]
            if folder.count("/") > 1 and folder not in named:
                out.append(folder)
        elif rel not in named:
            out.append(rel)
    return sorted(out)


def test_every_module_is_on_the_design_map():
    assert missing_from_map(source_modules(), _design_map()) == []


def test_map_check_finds_a_module_left_out():
    """Negative control: the map without one row reports that module."""
    text = _design_map().replace("`systems/monitors/guard.py`", "`guard`")
    assert missing_from_map(source_modules(), text) == ["systems/monitors/guard.py"]


def test_controller_names_are_the_factory_registry():
    from safl.systems.control.factory import CONTROLLERS
    from safl.systems.control.names import CONTROLLER_NAMES

    assert tuple(CONTROLLERS) == CONTROLLER_NAMES


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT.parent)


def test_the_front_door_loads_no_pydrake():
    """``safl --help`` and a bad argument are answered before pydrake is imported; a command
    that runs imports it (the positive control)."""
    probe = (
        "import sys\nfrom safl.cli import main\n"
        "code = main({argv})\nprint('EXIT', code, 'pydrake' in sys.modules, 'numba' in sys.modules)"
    )
    out = _run(probe.format(argv="['--help']"))
    assert "EXIT 0 False False" in out.stdout, out.stdout[-300:] + out.stderr
    out = _run(probe.format(argv="['simulate', '--duration', '-1']"))
    assert "EXIT 2 False False" in out.stdout and out.stderr.count("\n") == 1, out.stderr
    out = _run(probe.format(argv="['show-config', '--scenario', 'known-jacobian']"))
    assert "EXIT 0 True" in out.stdout, out.stdout[-300:]


@pytest.mark.parametrize(
    "argv",
    [[], ["simulate"], ["reproduce"], ["montecarlo"], ["study"], ["check-lyapunov"], ["show-config"], ["drive"]]
    + [["station"]],
)
def test_every_help_text_ends_with_a_newline(argv, capsys):
    from safl.cli import main

    assert main([*argv, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.endswith("\n") and not out.endswith("\n\n\n") and "usage: safl" in out


def test_every_scenario_command_takes_a_config_file(tmp_path, capsys):
    """check-lyapunov, simulate, montecarlo, show-config, drive and station take --config;
    check-lyapunov applies it (a field the file sets reaches the run's scenario)."""
    from safl.cli import make_parser

    parser = make_parser()
    for cmd in ("simulate", "montecarlo", "check-lyapunov", "show-config", "drive", "station"):
        args = parser.parse_args([cmd, "--config", "x.yaml"] + (["--seeds", "2"] if cmd == "montecarlo" else []))
        assert args.config == "x.yaml", cmd
    from safl.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("gains: {K_rr: [1, 2]}\n")
    assert main(["check-lyapunov", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "K_rr" in err, err


def test_a_run_validates_its_scenario_once(monkeypatch, tmp_path):
    """``safl simulate`` checks the scenario's fields once (load, flags, cost check and the
    builder share it); a changed scenario is checked again (negative control)."""
    from safl.models.scenarios import validation
    from safl.models.scenarios.io import load_scenario

    from safl.cli import main

    calls = []
    real = validation.check_scenario_fields
    monkeypatch.setattr(validation, "check_scenario_fields", lambda s: (calls.append(1), real(s)))
    code = main(
        ["simulate", "--scenario", "known-jacobian", "--duration", "0.2", "--json", "--no-plots"]
        + ["--out", str(tmp_path / "o")]
    )
    assert code == 0 and len(calls) == 1, calls
    sc = load_scenario("known-jacobian")
    validation.validate_scenario(sc)
    n = len(calls)
    validation.validate_scenario(sc)
    assert len(calls) == n  # unchanged: not again
    sc.duration_s = 1.0
    validation.validate_scenario(sc)
    assert len(calls) == n + 1  # changed: checked again


def test_the_engine_rule_is_the_same_from_python_and_the_cli():
    """MuJoCo with a continuous controller: ``simulate`` from Python samples it at the engine's
    step, as the command line does (the scenario of the result says so)."""
    pytest.importorskip("mujoco")
    from safl.analysis.runs.simulation import simulate
    from safl.models.scenarios.io import load_scenario
    from safl.models.scenarios.schema import engine_rule

    sc = load_scenario("known-jacobian")
    sc.engine, sc.duration_s = "mujoco", 0.05
    assert sc.sim_to_real.period_s == 0
    res = simulate(sc)
    assert res.scenario.sim_to_real.period_s == 1e-3 and res.scenario.robot.time_step == 1e-3
    assert sc.sim_to_real.period_s == 0  # the caller's scenario is not changed
    drake = load_scenario("known-jacobian")
    assert engine_rule(drake) is drake  # Drake's engine: nothing to change


def test_old_import_paths_warn_once_and_work():
    out = _run(
        "import warnings\nwarnings.simplefilter('always')\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    from safl.systems.factory import make_task_space_controller\n"
        "    from safl.analysis.simulation import simulate, build_closed_loop, initial_state\n"
        "    from safl.models.urdf_arm import load_arm\n"
        "import safl.systems.control.factory as f\n"
        "print(make_task_space_controller is f.make_task_space_controller)\n"
        "print([str(x.message) for x in w if x.category is FutureWarning])\n"
    )
    lines = out.stdout.splitlines()
    assert lines[0] == "True", out.stderr[-500:]
    msgs = eval(lines[1])
    assert len(msgs) == 3 and "safl.systems.factory moved to safl.systems.control.factory" in msgs[0], msgs


def test_a_name_that_never_existed_is_still_an_import_error():
    with pytest.raises(ModuleNotFoundError):
        import safl.systems.no_such_module  # noqa: F401


def test_public_names_from_the_top_package():
    import safl

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from safl import load_arm, make_task_space_controller, simulate  # noqa: F401
    assert callable(make_task_space_controller) and set(safl.PUBLIC) <= set(dir(safl))
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        safl.nothing  # noqa: B018


@pytest.mark.parametrize(
    "hide, argv, extra",
    [
        ("mujoco", ["simulate", "--scenario", "known-jacobian", "--engine", "mujoco", "--duration", "0.05"], "mujoco"),
        ("example-robot-data", ["simulate", "--scenario", "ur5-known-jacobian", "--duration", "0.05"], "robots"),
    ],
)
def test_a_missing_extra_is_one_line_naming_it(hide, argv, extra, tmp_path):
    """With the package hidden (a module blocked, or a distribution not found) the command
    prints one line naming the extra to install and exits 2 (no traceback)."""
    code = (
        "import sys, importlib.metadata as md\n"
        f"hide = {hide!r}\n"
        "sys.modules[hide] = None\n"
        "real = md.distribution\n"
        "def distribution(name):\n"
        "    if name == hide:\n"
        "        raise md.PackageNotFoundError(name)\n"
        "    return real(name)\n"
        "md.distribution = distribution\n"
        "from safl.cli import main\n"
        f"sys.exit(main({argv + ['--json', '--no-plots', '--out', str(tmp_path / 'o')]!r}))\n"
    )
    out = _run(code)
    assert out.returncode == 2, out.stderr[-800:]
    assert out.stderr.count("\n") == 1 and f"pip install 'safl[{extra}]'" in out.stderr, out.stderr


def test_a_packaged_own_arm_example_is_a_config_argument(capsys):
    """``--config own-arm:NAME`` is the packaged file (a wheel user has no examples/ folder); an
    unknown name is one line listing the examples (exit 2)."""
    from safl.models.scenarios.catalog import config_path, own_arm_example_path

    from safl.cli import main

    assert config_path("own-arm:xarm7") == own_arm_example_path("xarm7")
    assert config_path("my.yaml") == Path("my.yaml")
    assert main(["show-config", "--config", "own-arm:nope"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown name 'nope'; available: xarm7, z1" in err
