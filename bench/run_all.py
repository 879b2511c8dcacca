"""Run every benchmark: python bench/run_all.py"""

from __future__ import annotations

import bench_collision
import bench_dtw
import bench_gak

if __name__ == "__main__":
    bench_dtw.run()
    bench_gak.run()
    bench_collision.run()
