"""Notebooks keep their figures whatever backend the user's environment selects."""

import nbformat
from nbclient import NotebookClient

from pkpaper.paths import ROOT


def test_figures_survive_mplbackend_agg(monkeypatch):
    # headless servers and CI often set MPLBACKEND=Agg, which alone would drop every inline image
    monkeypatch.setenv("MPLBACKEND", "Agg")
    notebook = nbformat.read(ROOT / "notebooks" / "01_cartpole_curves.ipynb", as_version=4)
    NotebookClient(notebook, timeout=600, resources={"metadata": {"path": str(ROOT / "notebooks")}}).execute()
    images = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs
              if "image/png" in output.get("data", {})]
    assert images, "the figure cell lost its image under MPLBACKEND=Agg"
