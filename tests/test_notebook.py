"""examples/notebook.ipynb runs from top to bottom in a real kernel, draws tqdm bars and figures."""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parents[1] / "examples" / "notebook.ipynb"


def test_the_example_notebook_runs_with_progress_bars_and_figures(tmp_path: Path, monkeypatch) -> None:
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    pytest.importorskip("matplotlib")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # The kernel draws figures inline, as in Jupyter (the tests' own backend is Agg).
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": tmp_path}})
    client.execute()
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    build = nb.cells[2].outputs
    widget = "application/vnd.jupyter.widget-view+json"
    bars = [o for o in build if o.output_type == "display_data" and widget in o.data]
    text = "".join(o.get("text", "") for o in build) + "".join(o.data.get("text/plain", "") for o in bars)
    # tqdm's notebook widgets where ipywidgets is installed, its text bars otherwise.
    assert bars or "100%" in text, build
    images = [o for o in outputs if o.output_type in ("display_data", "execute_result") and "image/png" in o.data]
    assert len(images) >= 2  # the render and the views plot
    printed = "".join(o.get("text", "") for o in nb.cells[3].outputs if o.output_type == "stream")
    assert "depth" in printed and "covered" in printed
