"""The examples in ``examples/`` run (shortened through their arguments) and give what
safl's own runner gives for the same setup."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from safl.analysis.runs.simulation import simulate
from safl.models.scenarios.io import load_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name):
    sys.path.insert(0, str(EXAMPLES))
    try:
        spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(EXAMPLES))


def _runner(duration, seed=0):
    s = load_scenario("known-jacobian")
    s.duration_s, s.seed = duration, seed
    return simulate(s)


def test_embed_controller_matches_runner(capsys):
    ex = _load("embed_controller")
    assert ex.main(["--duration", "1.0"]) == 0
    printed = capsys.readouterr().out
    assert "actuation port" in printed and "task_error port" in printed
    out = ex.run(1.0)
    # same arm, gains (paper defaults), seed, q0 and integrator settings; the runner's
    # diagram also integrates [int e^2, int tau^2], which enters the integrator's error
    # control, so the two agree to about the integrator's tolerance, not bit for bit
    ref = _runner(1.0)
    np.testing.assert_allclose(out["e"], ref.e_final, rtol=1e-4)
    np.testing.assert_allclose(out["tau"], ref.tau[-1], rtol=0, atol=1e-4 * np.max(np.abs(ref.tau[-1])))
    other = _runner(1.0, seed=1)  # negative control: other initial estimates, other error
    assert not np.allclose(out["e"], other.e_final, rtol=1e-4)


def test_embed_default_context_is_not_singular():
    ex = _load("embed_controller")
    diagram, plant, ctrl, _ = ex.build_diagram()
    ctx = diagram.CreateDefaultContext()
    assert ctrl.get_output_port_sigma_min().Eval(ctrl.GetMyContextFromRoot(ctx))[0] > 0.1
    diagram0, _, ctrl0, _ = ex.build_diagram(q0=(0.0, 0.0))  # negative control: the README's old default
    ctx0 = diagram0.CreateDefaultContext()
    with pytest.raises(Exception, match="sigma_min"):
        ctrl0.get_output_port_actuation().Eval(ctrl0.GetMyContextFromRoot(ctx0))


def test_montecarlo_context_matches_rebuilt_runs(capsys):
    ex = _load("montecarlo_context")
    assert ex.main(["--seeds", "2", "--duration", "0.5"]) == 0
    assert "one diagram" in capsys.readouterr().out
    reused = ex.run_seeds([2, 0, 1], duration=1.0)  # out of order: no state leaks between runs
    for seed, int_e2 in reused.items():
        np.testing.assert_allclose(int_e2, _runner(1.0, seed).int_e2, rtol=1e-10)
    assert len({round(v, 14) for v in reused.values()}) == 3  # negative control: seeds differ


def test_linearize_matches_finite_differences(capsys):
    ex = _load("linearize")
    assert ex.main(["--time", "1.0"]) == 0
    out = ex.linearize(1.0)
    n = out["A"].shape[0]
    assert out["A"].shape == (n, n) and len(out["eigenvalues"]) == n
    assert out["max_rel_diff"] < 1e-6
    other = ex.linearize(3.0)  # negative control: another point of the trajectory, another A
    assert np.max(np.abs(other["A"] - out["A_fd"])) > 1e-3 * np.max(np.abs(out["A"]))


def test_readme_snippet_is_the_example_code():
    """The README's embedding snippet is ``build_diagram`` of examples/embed_controller.py,
    character for character (so the README shows code that the tests run)."""
    import inspect
    import re

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    m = re.search(r"<!-- example: examples/embed_controller.py build_diagram -->\n```python\n(.*?)```", readme, re.S)
    assert m, "README: the marked example block is missing"
    source = inspect.getsource(_load("embed_controller").build_diagram)
    assert m.group(1) == source
    # negative control: a changed line would be noticed
    assert m.group(1).replace("seed=0", "seed=1") != source
