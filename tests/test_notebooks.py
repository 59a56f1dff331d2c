"""The notebooks run, top to bottom, with their small built-in sizes (a broken notebook fails CI)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


def test_all_four_notebooks_are_present():
    assert [p.name for p in NOTEBOOKS] == [
        "01_simulate_diagram.ipynb",
        "02_safety_filter_ablation.ipynb",
        "03_perception.ipynb",
        "04_policy.ipynb",
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path):
    notebook = nbformat.read(path, as_version=4)
    client = NotebookClient(notebook, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    errors = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.get("outputs", []) if o.output_type == "error"]
    assert not errors
    assert any((tmp_path / "out" / "notebooks").iterdir())
