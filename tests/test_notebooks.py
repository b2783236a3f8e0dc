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


TWICE = {"01_reproduce_paper", "02_monte_carlo"}
"""The notebooks whose second run is in the default test run (the others': marked slow; each run
of 03, 04 and 05 costs minutes at CI size)."""

RUNS = [
    pytest.param(path, runs, id=f"{path.stem}-{'twice' if runs == 2 else 'once'}", marks=marks)
    for path in NOTEBOOKS
    for runs, marks in (((2, ()),) if path.stem in TWICE else ((1, ()), (2, pytest.mark.slow)))
]


@pytest.mark.parametrize("path,runs", RUNS)
def test_notebook_executes_and_writes_only_under_out(path, runs, tmp_path, monkeypatch):
    """Top to bottom in a fresh kernel, and with ``runs = 2`` again in the same directory (a
    second run must not trip over the first one's files); everything it writes lands in out/
    (ignored by git)."""
    monkeypatch.setenv("JAXSMC_NOTEBOOK_SIZE", "ci")
    for _ in range(runs):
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
