"""MuJoCo's side of the contact parity cases, for common/tests/mujoco.rs.

usage: python3 mujoco_contacts.py FILE@FRAME_SKIP[@slide]... -> one JSON object {file: {...}}
on stdout. FRAME_SKIP 0: the collision pairs only (a robot without a floor, pr2). `@slide`: the
robot rests stably at zero torque, so the slide case runs on it.

Per file, with zero torque unless said (the same rules as the Rust side of the test):
- collision_pairs: every geom pair MuJoCo's filter admits, from the compiled model (contype /
  conaffinity, weld bodies, the parent filter, <exclude>), each as two names (`name`, else
  `BODY#i`, the index among the body's geoms; the world is `world`);
- rest: the state MuJoCo's robot settles into in 1 s at zero torque from qpos0; every case
  starts from it (each case's `start`), in both simulators;
- drop: from rest with the root 0.3 m higher, the root body's height after 2 s;
- slide: from rest with the root given 2 m/s along x: the distance its root travels until it
  moves less than 0.01 m in 0.1 s (at most 5 s);
- gait: from rest, 300 env steps of ctrl_i(t) = 0.8 sin(2π t dt / 0.5 + i) clipped to the
  control range: the root body's x displacement; `perturbed`: the same from rest + 1e-6 noise
  (4 seeded draws), MuJoCo's own spread;
- stiff: the drop's height and the gait again, with MuJoCo's contacts made stiff (solref of 2
  timesteps, solimp 0.99-0.999): what separates MuJoCo's soft contacts from the rest.
"""
import json
import sys

import mujoco
import numpy as np


def geom_name(m, g):
    n = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
    if n:
        return n
    b = m.geom_bodyid[g]
    i = sum(1 for h in range(g) if m.geom_bodyid[h] == b)
    return f"{'world' if b == 0 else mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)}#{i}"


def collision_pairs(m):
    excluded = {(int(s) >> 16, int(s) & 0xFFFF) for s in m.exclude_signature[: m.nexclude]}
    excluded |= {(b, a) for a, b in excluded}
    pairs = []
    for a in range(m.ngeom):
        for b in range(a + 1, m.ngeom):
            ba, bb = m.geom_bodyid[a], m.geom_bodyid[b]
            wa, wb = m.body_weldid[ba], m.body_weldid[bb]
            if ba == bb or (wa == 0 and wb == 0) or wa == wb:
                continue
            if not ((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a])):
                continue
            pa, pb = m.body_weldid[m.body_parentid[wa]], m.body_weldid[m.body_parentid[wb]]
            if (pa == wb and wb != 0) or (pb == wa and wa != 0):
                continue
            if (int(ba), int(bb)) in excluded:
                continue
            pairs.append(sorted([geom_name(m, a), geom_name(m, b)]))
    return sorted(pairs)


def root_body(m):
    return int(m.jnt_bodyid[0])


def root_x_vel_dof(m):
    """The DoF whose velocity moves the root along x: a free joint's first, else the root's
    slide along x."""
    for j in range(m.njnt):
        if m.jnt_bodyid[j] != root_body(m):
            continue
        t = m.jnt_type[j]
        if t == mujoco.mjtJoint.mjJNT_FREE:
            return int(m.jnt_dofadr[j])
        if t == mujoco.mjtJoint.mjJNT_SLIDE and np.allclose(m.jnt_axis[j], [1, 0, 0]):
            return int(m.jnt_dofadr[j])
    raise SystemExit("no forward DoF on the root")


def raised(m, qpos, dz):
    qpos = qpos.copy()
    j = 0
    if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
        qpos[m.jnt_qposadr[j] + 2] += dz
    else:
        for j in range(m.njnt):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE and np.allclose(m.jnt_axis[j], [0, 0, 1]):
                qpos[m.jnt_qposadr[j]] += dz
    return qpos


def run(m, qpos, qvel, seconds, ctrl=None):
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    mujoco.mj_forward(m, d)
    for k in range(int(round(seconds / m.opt.timestep))):
        d.ctrl[:] = 0 if ctrl is None else ctrl(k)
        mujoco.mj_step(m, d)
    return d


def slide(m, start_qpos, start_qvel):
    d = mujoco.MjData(m)
    d.qpos[:] = start_qpos
    d.qvel[:] = start_qvel
    mujoco.mj_forward(m, d)
    b = root_body(m)
    x0 = float(d.xpos[b][0])
    window = int(round(0.1 / m.opt.timestep))
    xs = [x0]
    for _ in range(int(round(5.0 / m.opt.timestep))):
        mujoco.mj_step(m, d)
        xs.append(float(d.xpos[b][0]))
        if len(xs) > window and abs(xs[-1] - xs[-1 - window]) < 0.01:
            break
    return xs[-1] - x0, (len(xs) - 1) * m.opt.timestep


def gait_ctrl(m, frame_skip):
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    dt = m.opt.timestep * frame_skip

    def ctrl(k):
        t = k // frame_skip
        a = 0.8 * np.sin(2 * np.pi * t * dt / 0.5 + np.arange(m.nu))
        return np.clip(a, lo, hi)

    return ctrl


def reference(path, frame_skip, slides):
    m = mujoco.MjModel.from_xml_path(path)
    out = {"collision_pairs": collision_pairs(m), "qpos0": m.qpos0.tolist()}
    if frame_skip == 0:
        return out
    b = root_body(m)
    # Rest: where the robot settles in 1 s at zero torque from qpos0 (ant's qpos0 has its
    # ankles outside their range, and how each simulator pushes a joint back into range is
    # not what these cases measure). Every case starts from it, in both simulators.
    settled = run(m, m.qpos0, np.zeros(m.nv), 1.0)
    rest = settled.qpos.copy()
    out["rest"] = rest.tolist()
    start = raised(m, rest, 0.3)
    drop = run(m, start, np.zeros(m.nv), 2.0)
    out["drop"] = {"start": start.tolist(), "height": float(drop.xpos[b][2])}
    if slides:
        qvel = np.zeros(m.nv)
        qvel[root_x_vel_dof(m)] = 2.0
        dist, took = slide(m, rest, qvel)
        out["slide"] = {"start": [rest.tolist(), qvel.tolist()], "distance": dist, "seconds": took}
    out["gait"] = gaits(m, rest, frame_skip)
    # The trace of the misses: the same drop and gait, from the same starts, with MuJoCo's
    # contacts made stiff. Where ours matches this and not the default, the difference is
    # MuJoCo's soft contacts (solref/solimp), which our rapier contacts do not model.
    ms = stiffened(path)
    out["stiff"] = {
        "drop": float(run(ms, start, np.zeros(m.nv), 2.0).xpos[b][2]),
        "gait": gaits(ms, rest, frame_skip),
    }
    return out


def stiffened(path):
    """The model with every geom's contacts stiff: solref (2 timesteps, damping ratio 1), the
    shortest time constant MuJoCo keeps stable, and solimp (0.99, 0.999, 0.001)."""
    m = mujoco.MjModel.from_xml_path(path)
    m.geom_solref[:] = [2 * m.opt.timestep, 1.0]
    m.geom_solimp[:] = [0.99, 0.999, 0.001, 0.5, 2.0]
    return m


def gaits(m, rest, frame_skip):
    """The gait from rest, and (`perturbed`) from rest moved by 1e-6 (4 seeded draws): an
    open-loop gait on a free or planar root is chaotic, and these show how far MuJoCo's own
    answer spreads."""
    out = {"dx": gait(m, rest, frame_skip), "perturbed": []}
    rng = np.random.default_rng(0)
    for _ in range(4):
        q = rest + 1e-6 * rng.normal(size=m.nq)
        if m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE:
            q[3:7] /= np.linalg.norm(q[3:7])
        out["perturbed"].append(gait(m, q, frame_skip))
    return out


def gait(m, start, frame_skip):
    b = root_body(m)
    x0 = run(m, start, np.zeros(m.nv), 0.0).xpos[b][0]
    g = run(m, start, np.zeros(m.nv), 300 * frame_skip * m.opt.timestep, gait_ctrl(m, frame_skip))
    return float(g.xpos[b][0] - x0)


def main():
    out = {}
    for arg in sys.argv[1:]:
        path, skip, *flags = arg.split("@")
        out[path] = reference(path, int(skip), "slide" in flags)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
