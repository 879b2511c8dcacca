"""Run every benchmark: python bench/run_all.py"""

from __future__ import annotations

import bench_collision
import bench_dtw
import bench_fk
import bench_gak
import bench_plan

if __name__ == "__main__":
    bench_dtw.run()
    bench_gak.run()
    bench_collision.run()
    bench_fk.run()
    bench_plan.run()
