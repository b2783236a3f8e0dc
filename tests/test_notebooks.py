"""Every notebook runs top to bottom in a fresh kernel (CI size: JAXSMC_NOTEBOOK_SIZE=ci)."""

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))


def test_there_are_five_notebooks():
    assert [p.name for p in NOTEBOOKS] == [
        "01_reproduce_paper.ipynb",
        "02_monte_carlo.ipynb",
        "03_tune_gains.ipynb",
        "04_new_controller.ipynb",
        "05_robustness.ipynb",
    ]


def _execute(path, cwd):
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}
    )
    client.execute()  # raises CellExecutionError on any error
    return [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
        if o.get("output_type") == "error"
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes_twice_and_writes_only_under_out(path, tmp_path, monkeypatch):
    """Top to bottom in a fresh kernel, then again in the same directory (a second run must not
    trip over the first one's files); everything it writes lands in out/ (ignored by git)."""
    monkeypatch.setenv("JAXSMC_NOTEBOOK_SIZE", "ci")
    assert not _execute(path, tmp_path)
    assert not _execute(path, tmp_path)
    assert {p.name for p in tmp_path.iterdir()} <= {"out"}


def test_the_notebooks_are_the_build_scripts_cells():
    import importlib.util

    spec = importlib.util.spec_from_file_location("build", NOTEBOOKS[0].parent / "_build.py")
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    for path in NOTEBOOKS:
        cells = nbformat.read(path, as_version=4).cells
        assert [c.source for c in cells] == [src for _, src in build.NB[path.stem]], path.name
