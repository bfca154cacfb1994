"""MuJoCo's numbers for MJCF files, for common/tests/mujoco.rs.

usage: python3 mujoco_reference.py SEED FILE... -> one JSON object {file: {...}} on stdout.
Per file: each body's mass, centre of mass and inertia tensor about it (body frame), and world
position at qpos0; then 20 random states (seeded), each with qpos, qvel, the joint-space mass
matrix with armature (mj_fullM), the bias forces qfrc_bias (gravity and Coriolis), and the
spring and damper forces, separately.
"""
import json
import sys

import mujoco
import numpy as np


def quat_mat(q):
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=float))
    return m.reshape(3, 3)


def states(m, rng, n=20):
    out = []
    for _ in range(n):
        d = mujoco.MjData(m)
        qpos = m.qpos0.copy()
        for j in range(m.njnt):
            a = m.jnt_qposadr[j]
            t = m.jnt_type[j]
            if t == mujoco.mjtJoint.mjJNT_FREE:
                qpos[a:a + 3] += rng.uniform(-0.1, 0.1, 3) + [0.0, 0.0, 1.0]
                q = rng.normal(size=4)
                qpos[a + 3:a + 7] = q / np.linalg.norm(q)
            elif m.jnt_limited[j]:
                lo, hi = m.jnt_range[j]
                mid, half = (lo + hi) / 2, (hi - lo) / 2
                qpos[a] = mid + 0.8 * half * rng.uniform(-1, 1)
            else:
                qpos[a] += rng.uniform(-0.5, 0.5)
        qvel = rng.uniform(-1, 1, m.nv)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        out.append({
            "qpos": qpos.tolist(),
            "qvel": qvel.tolist(),
            "mass_matrix": full.tolist(),
            "bias": d.qfrc_bias.tolist(),
            "spring": d.qfrc_spring.tolist(),
            "damper": d.qfrc_damper.tolist(),
        })
    return out


def reference(path, rng):
    m = mujoco.MjModel.from_xml_path(path)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    bodies = []
    for b in range(m.nbody):
        r = quat_mat(m.body_iquat[b])
        inertia = r @ np.diag(m.body_inertia[b]) @ r.T
        bodies.append({
            "mass": float(m.body_mass[b]),
            "com": m.body_ipos[b].tolist(),
            "inertia": inertia.tolist(),
            "xpos": d.xpos[b].tolist(),
        })
    return {"bodies": bodies, "nv": int(m.nv), "states": states(m, rng)}


def main():
    seed = int(sys.argv[1])
    rng = np.random.default_rng(seed)
    print(json.dumps({p: reference(p, rng) for p in sys.argv[2:]}))


if __name__ == "__main__":
    main()
