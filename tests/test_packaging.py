"""Packaging: the wheel ships iamp_jax.kernels from kernels/, the leaf rule, the CLI."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from helpers import REPO


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(REPO),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(out),
        ],
        check=True,
    )
    (whl,) = out.glob("iamp_jax-*.whl")
    return whl


def test_wheel_imports_kernels_outside_source_tree(wheel, tmp_path):
    names = zipfile.ZipFile(wheel).namelist()
    assert "iamp_jax/kernels/__init__.py" in names
    assert (
        "iamp_jax/robot/models/iiwa14.xml" in names
        and "iamp_jax/robot/models/fetch_arm.xml" in names
    )
    assert not any(n.startswith("kernels/") for n in names)
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "-q",
            "--target",
            str(target),
            str(wheel),
        ],
        check=True,
    )
    code = (
        "import iamp_jax.kernels as k, numpy as np; "
        "print(k.__file__); print(float(k.dtw(np.zeros((3, 2)), np.ones((4, 2)))))"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={"PYTHONPATH": str(target)},
        capture_output=True,
        text=True,
        check=True,
    )
    path, value = res.stdout.split()
    assert Path(path).resolve().is_relative_to(target.resolve())
    # 4 aligned cells of squared cost 2 each: sqrt(8)
    assert float(value) == pytest.approx(8**0.5, rel=1e-6)


def test_kernels_is_a_leaf():
    for src in (REPO / "kernels").glob("*.py"):
        text = src.read_text()
        assert "iamp_jax" not in re.sub(r'""".*?"""', "", text, flags=re.S), src
        assert not re.search(r"^\s*(import kernels|from kernels)", text, flags=re.M), src
        for m in re.finditer(r"^\s*(?:import|from)\s+([\w.]+)", text, flags=re.M):
            assert m.group(1).split(".")[0] in {
                "jax",
                "numpy",
                "__future__",
                "typing",
                "",
            } or m.group(1).startswith("."), (src, m.group(1))


def test_cli_version_and_help():
    out = subprocess.run(
        [sys.executable, "-m", "iamp_jax.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
    )
    from iamp_jax import __version__

    assert __version__ in out.stdout
    out = subprocess.run(
        [sys.executable, "-m", "iamp_jax.cli", "--help"], capture_output=True, text=True, check=True
    )
    assert "demo" in out.stdout and "bench" in out.stdout


def test_bench_runs_each_benchmark_in_its_own_process(tmp_path, capsys):
    """``iamp bench`` starts a process per benchmark (all of bench/ in one process ran out
    of memory mappings), goes on after a failure and returns the failure's status."""
    from iamp_jax.cli import _bench

    (tmp_path / "_common.py").write_text("")
    record = tmp_path / "pids.txt"
    for name, body in (("a", "pass"), ("b", "raise SystemExit(3)"), ("c", "pass")):
        (tmp_path / f"bench_{name}.py").write_text(
            "import os\n"
            "def run():\n"
            f"    open({str(record)!r}, 'a').write(f'{name} {{os.getpid()}}\\n')\n"
            f"    {body}\n"
        )
    assert _bench(["a", "b", "c"], bench_dir=tmp_path, known=("a", "b", "c")) == 3
    runs = [line.split() for line in record.read_text().splitlines()]
    assert [n for n, _ in runs] == ["a", "b", "c"]
    pids = {int(p) for _, p in runs}
    assert len(pids) == 3 and os.getpid() not in pids
    assert "benchmark b failed (exit 3)" in capsys.readouterr().err
    assert _bench(["nope"], bench_dir=tmp_path, known=("a",)) == 2
    assert "unknown benchmark 'nope'" in capsys.readouterr().err


def test_reproduce_rejects_unknown_rows(capsys):
    """The rows themselves run end to end in CI (``iamp reproduce table1 --quick`` and
    ``table2 --quick``, checked by ``.ci/check_reproduce.py``)."""
    from iamp_jax.cli import main

    assert main(["reproduce", "table1", "--rows", "1x4", "3x3"]) == 2
    err = capsys.readouterr().err
    assert "unknown rows ['3x3']" in err and "'2x4'" in err
    assert main(["reproduce", "table2", "--quick", "--rows", "1x4"]) == 2  # a Table I row


def test_train_command_saves_a_predictor(tmp_path, capsys):
    from iamp_jax import human
    from iamp_jax.cli import main
    from iamp_jax.predict import IntentionPredictor

    db = human.synthetic.table_task(n_subjects=2, demos_per_subject=1, seed=5)
    files = [str(human.save_npz(d, tmp_path / f"demo{i}.npz")) for i, d in enumerate(db)]
    model = tmp_path / "model.npz"
    assert main(["train", *files, "--out", str(model), "--quick"]) == 0
    assert "predictor of 4 actions" in capsys.readouterr().out
    assert len(IntentionPredictor.load(model).action_names_) == 4
    assert main(["train", str(tmp_path / "missing.npz"), "--out", str(model)]) == 2
    (tmp_path / "bad.json").write_text("{}")
    assert main(["train", str(tmp_path / "bad.json"), "--out", str(model)]) == 2
    assert "unknown demonstration format" in capsys.readouterr().err


_TUNE = r"""
import os, warnings
os.environ.pop("XLA_FLAGS", None)
import iamp_jax as iamp

os.environ["IAMP_XLA_TUNING"] = "0"
assert not iamp.tune_xla_for_planning() and "XLA_FLAGS" not in os.environ
del os.environ["IAMP_XLA_TUNING"]
os.environ["XLA_FLAGS"] = "--xla_backend_extra_options=mine"
assert not iamp.tune_xla_for_planning()
assert os.environ["XLA_FLAGS"] == "--xla_backend_extra_options=mine"
os.environ["XLA_FLAGS"] = "--xla_cpu_enable_fast_math=false"
assert iamp.tune_xla_for_planning()
assert os.environ["XLA_FLAGS"] == "--xla_cpu_enable_fast_math=false " + iamp.PLANNING_XLA_FLAGS
import jax.numpy as jnp
assert float(jnp.sum(jnp.arange(4.0))) == 6.0  # the backend starts with the flag
assert iamp.tune_xla_for_planning()  # already in effect
os.environ["XLA_FLAGS"] = ""
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    assert not iamp.tune_xla_for_planning()
assert any("after the first JAX computation" in str(x.message) for x in w)
with warnings.catch_warnings():
    warnings.simplefilter("error")
    assert not iamp.tune_xla_for_planning(warn=False)
print("ok")
"""


def test_xla_tuning_applies_before_the_backend_starts_only():
    out = subprocess.run([sys.executable, "-c", _TUNE], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


_CACHE_RUN = """
import sys, warnings
import jax, jax.numpy as jnp
from jax import monitoring
import iamp_jax as iamp

events = []
monitoring.register_event_listener(lambda event, **kw: events.append(event))
iamp.enable_compilation_cache(sys.argv[1])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
f = jax.jit(lambda x: jnp.sin(x) @ x.T + 1.0)
value = float(f(jnp.arange(64.0).reshape(8, 8) / 64).sum())
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    iamp.enable_compilation_cache(sys.argv[1])  # too late: JAX has decided
late = any("first compile" in str(x.message) for x in w)
print("RESULT", value, events.count("/jax/compilation_cache/cache_hits"), late)
"""


def test_the_compilation_cache_is_written_once_and_loaded_by_the_next_process(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    runs = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", _CACHE_RUN, str(tmp_path / "cache")],
                             capture_output=True, text=True, timeout=300, env=env)  # fmt: skip
        assert out.returncode == 0, out.stderr[-2000:]
        runs.append(out.stdout.split("RESULT")[-1].split())
        if len(runs) == 1:
            entries = sorted(p.name for p in (tmp_path / "cache").iterdir())
            assert entries, "the first process wrote no cache entry"
    (v1, hits1, late1), (v2, hits2, late2) = runs
    assert v1 == v2 and int(hits1) == 0 and int(hits2) >= 1
    assert late1 == late2 == "True"
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == entries  # nothing new


def test_a_cache_that_cannot_be_a_folder_is_a_clear_error(tmp_path, capsys):
    from iamp_jax import enable_compilation_cache
    from iamp_jax.cli import main

    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ValueError, match="is a file"):
        enable_compilation_cache(f)
    with pytest.raises(ValueError, match="cannot write"):
        enable_compilation_cache(f / "below")
    assert main(["train", str(tmp_path / "missing.npz"), "--out", "m.npz", "--cache", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err
