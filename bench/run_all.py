"""Run every benchmark in bench/ (the same list as ``iamp bench``):
python bench/run_all.py [NAMES...]"""

from __future__ import annotations

import sys

from iamp_jax.cli import main

if __name__ == "__main__":
    raise SystemExit(main(["bench", *sys.argv[1:]]))
