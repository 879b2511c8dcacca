"""The docs' Python examples run, each page's blocks in order in one namespace."""

from __future__ import annotations

import re

import pytest

from helpers import REPO

PAGES = sorted(p for p in (REPO / "docs").rglob("*.md") if re.search(r"```python\n", p.read_text()))


def test_docs_have_examples():
    names = {p.relative_to(REPO / "docs").as_posix() for p in PAGES}
    assert {"getting-started.md", "tour.md", "guides/robot.md"} <= names, names


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(REPO / "docs").as_posix())
def test_python_blocks_run(page):
    blocks = re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
    namespace: dict = {}
    for code in blocks:
        exec(compile(code, str(page.relative_to(REPO)), "exec"), namespace)
