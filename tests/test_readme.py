"""Every code block of the README runs as shown (Python blocks in the default run; the shell
commands, which include the full default tuning, under -m slow)."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

README = (Path(__file__).parents[1] / "README.md").read_text()
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", README, re.S)


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    py = [src for lang, src in BLOCKS if lang == "python"]
    assert py
    for src in py:
        exec(compile(src, "README.md", "exec"), {})


def _commands():
    """The jaxsmc commands of the README's shell blocks, in order; from the set-up lines, the
    command after the install (``.venv/bin/jaxsmc tune ...``)."""
    cmds = []
    for lang, src in BLOCKS:
        if lang != "bash":
            continue
        for line in src.splitlines():
            line = line.split("  #")[0].strip().split("&& ")[-1]
            line = line.removeprefix(".venv/bin/")
            if line.startswith("jaxsmc "):
                cmds.append(line)
    return cmds


def test_readme_lists_setup_commands_first():
    first = [src for lang, src in BLOCKS if lang == "bash"][0].strip().splitlines()
    assert len(first) == 2 and "jaxsmc tune" in first[0] and "pytest" in first[1]


@pytest.mark.slow
def test_readme_shell_commands_run(tmp_path):
    """In order, in one directory (replay reads what evaluate wrote)."""
    cmds = _commands()
    assert len(cmds) >= 8
    for cmd in cmds:
        argv = shlex.split(cmd)
        p = subprocess.run([sys.executable, "-m", "jaxsmc.cli", *argv[1:]], cwd=tmp_path,
                           capture_output=True, text=True)
        assert p.returncode == 0, (cmd, p.stderr[-2000:])


def test_api_doc_example_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    doc = (Path(__file__).parents[1] / "docs" / "api.md").read_text()
    for src in re.findall(r"```python\n(.*?)```", doc, re.S):
        exec(compile(src, "docs/api.md", "exec"), {})
