"""Executes every notebook in ``notebooks/`` with nbclient, shortened by environment
variables, and checks they are committed without outputs, stay thin, state no number in
their prose (every number shown is printed by the run) and that the run's checks passed.

The kernel is the *current interpreter* (a kernel spec written to a temporary Jupyter
path), so the test does not depend on a ``python3`` kernel being registered in a fresh
virtual environment or CI machine.
"""

import base64
import json
import os
import re
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
#: the proof-versus-simulation notebooks (a ``report`` of check_lyapunov)
LYAPUNOV = [p for p in NOTEBOOKS if p.stem.startswith("lyapunov_")]
KERNEL = "safl-test-python"
#: appended to each notebook by the test: prints the live report of the run as JSON
PROBE = (
    'import json\nprint("SAFL_REPORT " + json.dumps({"passed": bool(report["passed"]), '
    '"num_samples": report["vdot_comparison"]["num_samples"]}))'
)
#: a measured number in markdown: a decimal, a power of ten, or an integer of 3+ digits
NUMBER_IN_PROSE = re.compile(r"\d+\.\d+|\\times\s*10\^|10\^\{|\d[eE][-+]?\d|\b\d{3,}\b")


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory):
    root = tmp_path_factory.mktemp("jupyter")
    spec = root / "kernels" / KERNEL
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                "display_name": "safl test (current interpreter)",
                "language": "python",
            }
        )
    )
    return root


def test_notebooks_exist():
    names = {p.stem for p in NOTEBOOKS}
    assert {"lyapunov_known_jacobian", "lyapunov_uncertain_jacobian", "lyapunov_redundant"} <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_saved_without_outputs_and_thin(path):
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, f"{path.name}: saved with outputs"
            assert "class " not in cell.source, f"{path.name}: notebooks must not define classes"
        # built by concatenation, so that a repository-wide grep finds no such reference
        for ref in ("paper-" + "notes", "drake-" + "notes", "/work/"):
            assert ref not in cell.source, f"{path.name}: refers to {ref!r}, which is not in the repository"
        if cell.cell_type == "markdown":
            found = NUMBER_IN_PROSE.findall(cell.source)
            assert not found, f"{path.name}: numbers in the prose {found}: print them from the run instead"


def test_number_in_prose_pattern_catches_measured_numbers():
    """Negative control of the prose check: the sentences that used to be in the notebooks."""
    for old in (
        "agree to $7.6\\times10^{-15}$ of the summed term magnitudes",
        "over 607 samples",
        "max $\\|\\epsilon\\| = 0.72$ N m",
        "$\\kappa = 4.6\\times10^{21}$",
        "gamma 3.5e7",
    ):
        assert NUMBER_IN_PROSE.search(old), old
    assert not NUMBER_IN_PROSE.search("the torque (42) and the update (43); the 60 s run; (26)-(28)")


def _report_of(outputs) -> dict:
    lines = [ln for o in outputs for ln in o.get("text", "").splitlines() if ln.startswith("SAFL_REPORT ")]
    assert len(lines) == 1, f"probe printed {lines}"
    return json.loads(lines[0][len("SAFL_REPORT ") :])


def _check_report(rep: dict, text: str) -> None:
    """The run's checks passed, and the summary prints the run's own sample count."""
    assert rep["passed"] is True, f"the notebook's report says the checks failed: {rep}"
    assert f"samples analysed: {rep['num_samples']} over" in text


#: the Lyapunov notebooks are opt-in (``-m slow``; 7-10 s each): the analysis each calls
#: (``check_lyapunov`` on its law) is checked by tests/test_lyapunov.py in the default suite,
#: every notebook's form by test_notebook_saved_without_outputs_and_thin, and a notebook's run
#: through Jupyter's kernel by test_linearization_notebook_runs (default)
DEFAULT_NOTEBOOK = None


@pytest.mark.parametrize(
    "path",
    [p if p.stem == DEFAULT_NOTEBOOK else pytest.param(p, marks=pytest.mark.slow) for p in LYAPUNOV],
    ids=[p.stem for p in LYAPUNOV],
)
def test_notebook_runs(path, kernel_env, monkeypatch):
    monkeypatch.setenv("JUPYTER_PATH", str(kernel_env))
    # the inline backend (what Jupyter uses): figures come back as image/png outputs
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    monkeypatch.setenv("SAFL_NOTEBOOK_DURATION", "2.0")
    monkeypatch.setenv("SAFL_NOTEBOOK_FIT_SAMPLES", "80")
    monkeypatch.setenv("SAFL_NOTEBOOK_SUBTASK_SAMPLES", "200")
    nb = nbformat.read(path, as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell(PROBE))
    # negative control, in the same kernel: a failed report must be seen as failed
    nb.cells.append(nbformat.v4.new_code_cell('report["passed"] = False'))
    nb.cells.append(nbformat.v4.new_code_cell(PROBE))
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name=KERNEL, resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()  # raises CellExecutionError on any failing cell
    text = "".join(o.get("text", "") for c in nb.cells[:-3] if c.cell_type == "code" for o in c.get("outputs", []))
    assert "Vdot (a) vs (b)" in text
    assert any(
        o.get("output_type") == "display_data" and "image/png" in o.get("data", {})
        for c in nb.cells
        for o in c.get("outputs", [])
    ), "no figure was drawn"
    if os.environ.get("SAFL_NOTEBOOK_SAVE_FIGURES"):  # for looking at the figures
        for k, o in enumerate(o for c in nb.cells for o in c.get("outputs", []) if "image/png" in o.get("data", {})):
            Path(os.environ["SAFL_NOTEBOOK_SAVE_FIGURES"], f"{path.stem}_{k}.png").write_bytes(
                base64.b64decode(o["data"]["image/png"])
            )
    _check_report(_report_of(nb.cells[-3].outputs), text)
    with pytest.raises(AssertionError, match="checks failed"):
        _check_report(_report_of(nb.cells[-1].outputs), text)


LINEARIZATION_PROBE = (
    'import json\nprint("SAFL_REPORT " + json.dumps({"passed": bool(report["passed"]), "num_samples": 0}))'
)


def test_linearization_notebook_runs(kernel_env, monkeypatch):
    """The linearization notebook: AutoDiff A matches central differences (its report), the
    mode table is printed from the run, a figure is drawn; the failed-report control must
    be seen as failed."""
    path = Path(__file__).resolve().parents[1] / "notebooks" / "linearization.ipynb"
    monkeypatch.setenv("JUPYTER_PATH", str(kernel_env))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    monkeypatch.setenv("SAFL_NOTEBOOK_LINEARIZE_T", "1.0")
    nb = nbformat.read(path, as_version=4)
    nb.cells += [
        nbformat.v4.new_code_cell(LINEARIZATION_PROBE),
        nbformat.v4.new_code_cell('report["passed"] = False'),
        nbformat.v4.new_code_cell(LINEARIZATION_PROBE),
    ]
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name=KERNEL, resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()
    text = "".join(o.get("text", "") for c in nb.cells[:-3] if c.cell_type == "code" for o in c.get("outputs", []))
    assert "AutoDiff vs central differences" in text and "| joint-space PD 1 |" in text and "t = 1 s" in text
    assert any("image/png" in o.get("data", {}) for c in nb.cells for o in c.get("outputs", [])), "no figure"
    assert _report_of(nb.cells[-3].outputs)["passed"] is True
    assert _report_of(nb.cells[-1].outputs)["passed"] is False  # negative control
