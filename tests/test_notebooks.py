"""The notebooks in notebooks/ run from top to bottom (nbclient), so they never rot."""

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("GELNET_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("GELNET_TUTORIAL_FULL", raising=False)
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors


@pytest.mark.slow
def test_tutorial_on_the_simulated_demo_gel(tmp_path, monkeypatch):
    """The tutorial's full path: simulate the demo gel with the embedded engine, analyse it with every class."""
    monkeypatch.setenv("GELNET_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("GELNET_TUTORIAL_FULL", "1")
    path = next(p for p in NOTEBOOKS if p.stem == "tutorial")
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=900, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors
