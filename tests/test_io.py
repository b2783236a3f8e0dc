"""Writing results (jaxsmc.io): atomic writes, the TOML writer, JSON-safe metrics."""

import json
import os
import tomllib

import numpy as np
import pytest

import jaxsmc
from jaxsmc import io


def test_atomic_write_replaces_whole_files_and_leaves_nothing_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "sub" / "out.txt"
    assert io.atomic_write(path, "first") == path  # the folder is created
    io.atomic_write(path, b"second")
    assert path.read_bytes() == b"second"
    with pytest.raises(TypeError):  # fails while writing
        io.atomic_write(path, object())

    def interrupted(src, dst):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)  # fails after writing, before the rename
    with pytest.raises(KeyboardInterrupt):
        io.atomic_write(path, "third")
    assert path.read_bytes() == b"second"
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.txt"]  # no temporary left


@pytest.mark.parametrize("mask", [0o022, 0o077])
def test_atomic_write_honours_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        path = io.atomic_write(tmp_path / "out.txt", "x")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask


def test_toml_dumps_round_trips_a_config():
    for raw in (jaxsmc.load("paper"), jaxsmc.load("pid", overrides=["reference.kind=figure8"])):
        assert tomllib.loads(io.toml_dumps(raw)) == raw
    odd = {
        "a": {
            "flag": True,
            "name": 'say "hi"',
            "n": np.int64(3),
            "v": np.array([0.1, 1e-300]),
            "sub": {"x": -0.0},
        }
    }
    assert tomllib.loads(io.toml_dumps(odd)) == {
        "a": {"flag": True, "name": 'say "hi"', "n": 3, "v": [0.1, 1e-300], "sub": {"x": -0.0}}
    }


def test_json_has_no_non_finite_numbers(tmp_path):
    p = io.write_json(
        tmp_path / "m.json",
        {"a": np.float32(1.5), "b": [np.inf, np.nan, 2], "c": np.array([True, False]), "d": np.int32(4)},
    )
    assert json.loads(p.read_text()) == {"a": 1.5, "b": [None, None, 2], "c": [True, False], "d": 4}


def test_gains_are_written_at_the_precision_they_were_computed_in():
    from jaxsmc.tuner.report import _shortest

    assert _shortest(np.float32(0.9)) == 0.9 and _shortest(np.float64(0.1 + 0.2)) == 0.1 + 0.2
    rng = np.random.default_rng(0)
    for v in rng.uniform(1e-4, 300.0, 64).astype(np.float32):
        assert np.float32(_shortest(v)) == v  # reads back to the same float32
        assert len(repr(_shortest(v))) <= 12
