"""The README's quick start and example stay true: the commands CI runs, the links, and
what the example prints."""

from __future__ import annotations

import contextlib
import io
import re

import pytest

from helpers import REPO

README = (REPO / "README.md").read_text()


def test_quick_start_is_two_commands_and_ci_runs_the_test_command():
    block = re.search(r"## Quick start.*?```bash\n(.*?)```", README, flags=re.S).group(1)
    commands = [line for line in block.splitlines() if line.strip()]
    assert len(commands) == 2
    assert "iamp demo" in commands[0]
    test_cmd = commands[1].split("&&")[-1].strip()
    assert test_cmd.startswith("python -m pytest")
    # CI runs exactly that command (through its run_pytest wrapper, which fails on exit 5)
    ci = (REPO / ".ci" / "run").read_text()
    args = test_cmd.removeprefix("python -m pytest").strip()
    assert 'python -m pytest "$@"' in ci
    assert re.search(rf"^run_pytest {re.escape(args)}$", ci, flags=re.M), args


def test_readme_is_short_and_its_links_resolve():
    assert len(README.splitlines()) <= 200
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        if "://" in target:
            continue
        assert (REPO / target).exists(), target


def _run_examples() -> list[str]:
    blocks = re.findall(r"```python\n(.*?)```", README, flags=re.S)
    assert blocks
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        for code in blocks:
            exec(compile(code, "README.md", "exec"), {})
    return out.getvalue().splitlines()


@pytest.mark.slow
def test_python_examples_print_what_they_say():
    lines = _run_examples()
    assert len(lines) == 3, lines
    # ok, <= 1 - delta = 0.05
    status, bound = lines[0].split()
    assert status == "ok"
    assert 0.0 <= float(bound) <= 0.05
    # (16, 7), table clearance in m (>= 0: the plan does not touch the table)
    shape, clearance = lines[1].rsplit(" ", 1)
    assert shape == "(16, 7)"
    assert float(clearance) >= 0.0
    # True 0.0: the plan itself was ok
    assert lines[2] == "True 0.0"
