"""Every file of the repository that the README and the reference docs name exists (the
changelog and the dated notes speak of the past and may name files since removed)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# a path under one of the repository's folders, not a pattern (<preset>, *.toml, {a,b})
PATH = re.compile(r"(?<![\w./-])((?:tests|src|docs|tuning|benchmarks|notebooks|\.ci)/[\w./-]*\w)(?![\w<*{-])")


def _cited(md: Path) -> set[str]:
    return {m.group(1) for m in PATH.finditer(md.read_text())}


@pytest.mark.parametrize("md", DOCS, ids=lambda p: p.name)
def test_every_cited_repository_path_exists(md):
    missing = sorted(p for p in _cited(md) if not (ROOT / p).exists())
    assert not missing, f"{md.name} cites {missing}"


def test_the_check_sees_paths():
    assert "tests/test_registry.py" in _cited(ROOT / "docs" / "architecture.md")
    assert PATH.search("see `tuning/pid-<preset>.toml`") is None  # a pattern, not a path
