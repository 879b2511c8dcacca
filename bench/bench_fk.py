"""FK of 4096 iiwa14 configurations: ours vs mjx.kinematics, pytorch-kinematics and MuJoCo C.

Issue 3/5 targets: at least 300x faster than ``mjx.kinematics`` and at least 10x faster than
pytorch-kinematics' batched FK (torch CPU). The MuJoCo C figure is per configuration.
Our rows: ``spheres(q)`` (FK plus the collision sphere centres: the planner's call and the
figure the targets apply to) and ``fk(q)`` (link frames as 4x4). Speedups are relative to
the first row.
Run: python bench/bench_fk.py [--n 4096] [--json FILE]
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import mujoco
import numpy as np
from _common import main, report, time_jax, time_py

from iamp_jax import robot
from iamp_jax.robot._robot import _bundled


def run(n: int = 4096, out: str | None = None):
    r = robot.iiwa14()
    lo, hi = np.asarray(r.q_limits[:, 0]), np.asarray(r.q_limits[:, 1])
    Q = np.random.default_rng(0).uniform(lo, hi, (n, 7)).astype(np.float32)
    f = jax.jit(jax.vmap(r.fk))
    c, t = time_jax(f, Q)
    fs = jax.jit(jax.vmap(r.spheres))  # FK inside, then the sphere centres
    cs, ts = time_jax(fs, Q)
    rows = [
        dict(
            impl=f"iamp_jax spheres(q): FK + {r.n_spheres} spheres",
            n=n,
            compile_s=cs,
            run_ms=ts * 1e3,
        ),
        dict(impl="iamp_jax Robot.fk (unrolled JAX, vmap)", n=n, compile_s=c, run_ms=t * 1e3),
    ]

    m = mujoco.MjModel.from_xml_path(str(_bundled("iiwa14.xml")))
    d = mujoco.MjData(m)

    def mj_loop():
        for q in Q:
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)

    tc = time_py(mj_loop, repeats=3)
    rows.append(dict(impl="MuJoCo C mj_kinematics (loop)", n=n, compile_s=0.0, run_ms=tc * 1e3))

    from mujoco import mjx

    mm = mjx.put_model(m)
    dd = mjx.make_data(mm)
    g = jax.jit(jax.vmap(lambda q: mjx.kinematics(mm, dd.replace(qpos=q)).xpos))
    cm, tm = time_jax(g, Q, repeats=3)
    rows.append(dict(impl="mujoco-mjx kinematics (vmap, CPU)", n=n, compile_s=cm, run_ms=tm * 1e3))

    if importlib.util.find_spec("pytorch_kinematics") and importlib.util.find_spec("rtbdata"):
        import pytorch_kinematics as pk
        import rtbdata
        import torch

        urdf = (
            Path(rtbdata.__file__).parent
            / "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
        )
        chain = pk.build_serial_chain_from_urdf(urdf.read_text(), "tool0")
        Qt = torch.tensor(Q)
        chain.forward_kinematics(Qt, end_only=False)
        tp = time_py(lambda: chain.forward_kinematics(Qt, end_only=False), repeats=5)
        rows.append(
            dict(
                impl="pytorch-kinematics (batched, torch CPU)", n=n, compile_s=0.0, run_ms=tp * 1e3
            )
        )
    for row in rows:
        row["us_per_config"] = row["run_ms"] * 1e3 / n
        row["ours_speedup"] = row["run_ms"] / rows[0]["run_ms"]
    return report("fk", rows, out)


if __name__ == "__main__":
    main(run, "n", 4096, "number of configurations")
