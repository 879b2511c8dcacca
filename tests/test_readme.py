"""The README's quick start and examples stay true."""

from __future__ import annotations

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


@pytest.mark.slow
def test_python_examples_run():
    blocks = re.findall(r"```python\n(.*?)```", README, flags=re.S)
    assert blocks
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})
