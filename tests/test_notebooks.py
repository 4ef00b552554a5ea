"""Executes every notebook in ``notebooks/`` with nbclient, shortened by environment
variables, and checks they are committed without outputs and stay thin.

The kernel is the *current interpreter* (a kernel spec written to a temporary Jupyter
path), so the test does not depend on a ``python3`` kernel being registered in a fresh
virtual environment or CI machine.
"""

import json
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
KERNEL = "safl-test-python"


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory):
    root = tmp_path_factory.mktemp("jupyter")
    spec = root / "kernels" / KERNEL
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "safl test (current interpreter)", "language": "python"}))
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


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, kernel_env, monkeypatch):
    monkeypatch.setenv("JUPYTER_PATH", str(kernel_env))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.setenv("SAFL_NOTEBOOK_DURATION", "2.0")
    monkeypatch.setenv("SAFL_NOTEBOOK_FIT_SAMPLES", "80")
    monkeypatch.setenv("SAFL_NOTEBOOK_SUBTASK_SAMPLES", "200")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name=KERNEL,
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()  # raises CellExecutionError on any failing cell
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "Vdot (a) vs (b)" in text
