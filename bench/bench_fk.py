"""FK of 4096 iiwa14 configurations: ours vs pytorch-kinematics, mjx.kinematics and MuJoCo C.

Issue 3/5 and 7/8 targets: at least 10x faster than pytorch-kinematics' batched FK (torch
CPU) on equal output, and at least 300x faster than ``mjx.kinematics``. Two comparisons of
equal output:

- link frames: our ``fk`` ((B, L, 4, 4)) against ``chain.forward_kinematics(Q,
  end_only=False)`` (every link's (B, 4, 4) frame);
- collision spheres: our ``spheres`` ((B, S, 4)) against pytorch-kinematics' frames
  followed by the same sphere placement in torch, batched. The rtb-data URDF's link frames
  differ from our MJCF's by fixed transforms, found at q = 0, so the torch placement uses
  our sphere centres expressed in the URDF link frames; the two sets of spheres are checked
  to agree (to the URDF's 0.44 mm offsets) before timing.

Our rows run batched (q of shape (B, dof)) and under ``vmap``. pytorch-kinematics runs with
as many torch threads as cores and with one; ``speedup_vs_pk`` is the faster of the two
times of the same output over the row's time. The MuJoCo C figure is a loop over
configurations. Compile time is reported apart from run time.
Run: python bench/bench_fk.py [--n 4096] [--json FILE]
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import jax
import mujoco
import numpy as np
from _common import main, report, time_jax, time_py

from iamp_jax import robot
from iamp_jax.robot._robot import _bundled

SPHERE_TOL = 2e-3  # m: the URDF's 0.44 mm joint offsets, carried along the arm


def run(n: int = 4096, out: str | None = None):
    r = robot.iiwa14()
    lo, hi = np.asarray(r.q_limits[:, 0]), np.asarray(r.q_limits[:, 1])
    Q = np.random.default_rng(0).uniform(lo, hi, (n, 7)).astype(np.float32)
    pk_ms = _pk_times(r, Q)
    rows = []

    def ours(impl, fn, output, repeats=10):
        c, t = time_jax(fn, Q, repeats=repeats)
        rows.append(dict(impl=impl, output=output, n=n, compile_s=c, run_ms=t * 1e3))

    ours("iamp_jax fk(Q), batched", jax.jit(r.fk), "frames")
    ours("iamp_jax fk, vmap", jax.jit(jax.vmap(r.fk)), "frames")
    ours(f"iamp_jax spheres(Q), batched: FK + {r.n_spheres} spheres", jax.jit(r.spheres), "spheres")
    ours("iamp_jax spheres, vmap", jax.jit(jax.vmap(r.spheres)), "spheres")
    for (threads, output), ms in pk_ms.items():
        impl = f"pytorch-kinematics {output}, {threads} torch thread(s)"
        rows.append(dict(impl=impl, output=output, n=n, run_ms=ms))
    best = {}  # the faster pytorch-kinematics figure of each output
    for (_, output), ms in pk_ms.items():
        best[output] = min(ms, best.get(output, np.inf))

    m = mujoco.MjModel.from_xml_path(str(_bundled("iiwa14.xml")))
    d = mujoco.MjData(m)

    def mj_loop():
        for q in Q:
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)

    tc = time_py(mj_loop, repeats=3)
    rows.append(dict(impl="MuJoCo C mj_kinematics (loop)", output="frames", n=n, run_ms=tc * 1e3))

    from mujoco import mjx

    mm = mjx.put_model(m)
    dd = mjx.make_data(mm)
    g = jax.jit(jax.vmap(lambda q: mjx.kinematics(mm, dd.replace(qpos=q)).xpos))
    cm, tm = time_jax(g, Q, repeats=3)
    rows.append(
        dict(
            impl="mujoco-mjx kinematics (vmap, CPU)",
            output="frames",
            n=n,
            compile_s=cm,
            run_ms=tm * 1e3,
        )
    )
    for row in rows:
        row.setdefault("compile_s", 0.0)
        row["us_per_config"] = row["run_ms"] * 1e3 / n
        if row["output"] in best:
            row["speedup_vs_pk"] = best[row["output"]] / row["run_ms"]
    return report("fk", rows, out)


def _pk_times(r, Q) -> dict:
    """{(torch threads, output): ms} of pytorch-kinematics frames and frames + sphere
    placement, with as many torch threads as cores and with one ({} when
    pytorch-kinematics or rtb-data is missing). One thread is there because two OpenMP
    threads on two cores slow down by up to 30x when another process holds a core."""
    if not (importlib.util.find_spec("pytorch_kinematics") and importlib.util.find_spec("rtbdata")):
        return {}
    import pytorch_kinematics as pk
    import rtbdata
    import torch

    urdf = (
        Path(rtbdata.__file__).parent
        / "xacro/kuka_description/kuka_lbr_iiwa/urdf/lbr_iiwa_14_r820.urdf"
    )
    chain = pk.build_serial_chain_from_urdf(urdf.read_text(), "tool0")
    names = chain.get_link_names()  # base_link, link_1 .. link_7, tool0: ours in order
    assert len(names) == r.n_links, (names, r.link_names)
    Qt = torch.tensor(Q)

    def frames():
        return chain.forward_kinematics(Qt, end_only=False)

    local = _urdf_sphere_local(r, chain, names)  # (S, 4) in the URDF link frames
    link = torch.tensor(r.sphere_link)
    radius = torch.tensor(np.asarray(r.sphere_radius))

    def spheres():
        T = torch.stack([f.get_matrix() for f in frames().values()], dim=1)  # (B, L, 4, 4)
        c = torch.einsum("bsij,sj->bsi", T[:, link, :3], local)  # (B, S, 3)
        return torch.cat([c, radius.expand(len(Qt), -1)[..., None]], dim=2)

    err = np.abs(spheres().numpy() - np.asarray(jax.jit(r.spheres)(Q))).max()
    print(f"pytorch-kinematics spheres vs ours: max |difference| {err * 1e3:.3f} mm")
    assert err < SPHERE_TOL, err
    out = {}
    for threads in dict.fromkeys((os.cpu_count(), 1)):
        torch.set_num_threads(threads)
        print(f"torch threads: {torch.get_num_threads()} (the machine has {os.cpu_count()} cores)")
        for output, fn in (("frames", frames), ("spheres", spheres)):
            for _ in range(5):  # warm up torch's allocator and thread pool
                fn()
            out[threads, output] = time_py(fn, repeats=10) * 1e3
    return out


def _urdf_sphere_local(r, chain, names):
    """(S, 4) homogeneous sphere centres in the URDF link frames: our centre mapped by the
    fixed transform between our link frame and the URDF's, measured at q = 0."""
    import torch

    zero = torch.zeros(1, r.dof)
    theirs = {
        k: v.get_matrix()[0].double().numpy()
        for k, v in chain.forward_kinematics(zero, end_only=False).items()
    }
    mine = np.asarray(r.fk(np.zeros(r.dof, np.float32)), np.float64)
    local = np.c_[np.asarray(r.sphere_local, np.float64), np.ones(r.n_spheres)]
    out = [np.linalg.solve(theirs[names[i]], mine[i]) @ p for p, i in zip(local, r.sphere_link)]
    return torch.tensor(np.asarray(out), dtype=torch.float32)


if __name__ == "__main__":
    main(run, "n", 4096, "number of configurations")
