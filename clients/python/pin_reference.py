#!/usr/bin/env python3
"""An independent reference for ramp's reduced chains: Pinocchio (the `pin` package).

Given a URDF and the chain ramp reduced it to (`plant describe --json`), this builds Pinocchio's
own model of the file, locks every joint that ramp locked at ramp's value
(`pinocchio.buildReducedModel`, which merges fixed and locked subtrees by itself), sets the
armature ramp reports, and prints JSON:

- `joints`: the reduced model's joint names, in order (they must be ramp's chain);
- `states`: random (q, v, tau) with Pinocchio's M(q) (CRBA, armature included),
  N(q, v) = RNEA(q, v, 0) + damping·v + friction·sign(v), and q̈ by ABA;
- with `--torque FILE` (rows t,tau1..taun, one per 1 ms, held over it): `trajectory`, the states
  after each period integrated by RK4 with `--substeps` steps of ABA, from `--q0`/`--qd0`, in the
  coordinates `plant simulate` prints (angles, not Pinocchio's cos/sin of continuous joints).

Used by the test suite only (`tests/tests/arms.rs`); `setup.sh --reference` installs `pin`.
"""

import argparse
import csv
import json
import math
import sys

import numpy as np
import pinocchio as pin


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("urdf")
    ap.add_argument("describe", help="ramp's `plant describe --json` of the same file and options")
    ap.add_argument("--states", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--gravity", default="0,0,-9.81")
    ap.add_argument("--torque")
    ap.add_argument("--q0")
    ap.add_argument("--qd0")
    ap.add_argument("--substeps", type=int, default=4)
    a = ap.parse_args()

    with open(a.describe) as f:
        desc = json.load(f)
    chain = [j["name"] for j in desc["joints"]]
    locked = {l["name"]: l["value"] for l in desc["locked"]}

    full = pin.buildModelFromUrdf(a.urdf)
    q_ref = pin.neutral(full)
    lock_ids = []
    for jid in range(1, full.njoints):
        name = full.names[jid]
        if name in chain:
            continue
        if name not in locked:
            sys.exit(f"pin_reference: joint {name!r} is neither in ramp's chain nor locked by it")
        lock_ids.append(jid)
        set_q(full, q_ref, jid, locked[name])
    model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
    names = [model.names[j] for j in range(1, model.njoints)]
    model.gravity.linear = np.array([float(x) for x in a.gravity.split(",")])
    arm = np.array([j.get("armature", 0.0) for j in desc["joints"]])
    if len(arm) == model.nv:
        model.armature = arm
    data = model.createData()
    damping = np.array(model.damping)
    friction = np.array(model.friction)

    def to_q(theta):
        q = pin.neutral(model)
        for jid in range(1, model.njoints):
            set_q(model, q, jid, theta[model.joints[jid].idx_v])
        return q

    def n_vec(q, v):
        return pin.rnea(model, data, q, v, np.zeros(model.nv)) + damping * v + friction * np.sign(v)

    def qdd(theta, v, tau):
        q = to_q(theta)
        return pin.aba(model, data, q, v, tau - damping * v - friction * np.sign(v))

    rng = np.random.default_rng(a.seed)
    states = []
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    for _ in range(a.states):
        theta = np.zeros(model.nv)
        for jid in range(1, model.njoints):
            j = model.joints[jid]
            iq, iv = j.idx_q, j.idx_v
            if j.nq == 1 and np.isfinite(lo[iq]) and np.isfinite(hi[iq]) and hi[iq] > lo[iq]:
                theta[iv] = rng.uniform(lo[iq], hi[iq])
            else:
                theta[iv] = rng.uniform(-math.pi, math.pi)
        v = rng.uniform(-1.5, 1.5, model.nv)
        tau = rng.uniform(-5.0, 5.0, model.nv)
        q = to_q(theta)
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        states.append({
            "q": theta.tolist(), "qd": v.tolist(), "tau": tau.tolist(),
            "m": m.tolist(), "n": n_vec(q, v).tolist(), "qdd": qdd(theta, v, tau).tolist(),
        })
    out = {"joints": names, "nv": model.nv, "states": states,
           "damping": damping.tolist(), "friction": friction.tolist()}

    if a.torque:
        with open(a.torque) as f:
            rows = [[float(x) for x in r[1:]] for i, r in enumerate(csv.reader(f)) if i > 0 and r]
        theta = np.array([float(x) for x in a.q0.split(",")]) if a.q0 else np.zeros(model.nv)
        v = np.array([float(x) for x in a.qd0.split(",")]) if a.qd0 else np.zeros(model.nv)
        h = 1e-3 / a.substeps
        traj = [theta.tolist() + v.tolist()]
        for tau in rows:
            tau = np.array(tau)
            for _ in range(a.substeps):
                k1q, k1v = v, qdd(theta, v, tau)
                k2q, k2v = v + 0.5 * h * k1v, qdd(theta + 0.5 * h * k1q, v + 0.5 * h * k1v, tau)
                k3q, k3v = v + 0.5 * h * k2v, qdd(theta + 0.5 * h * k2q, v + 0.5 * h * k2v, tau)
                k4q, k4v = v + h * k3v, qdd(theta + h * k3q, v + h * k3v, tau)
                theta = theta + h / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
                v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
            traj.append(theta.tolist() + v.tolist())
        out["trajectory"] = traj
    json.dump(out, sys.stdout)


def set_q(model, q, jid, value):
    """Joint jid at position `value` (an angle for continuous joints, stored as cos, sin)."""
    j = model.joints[jid]
    if j.nq == 2:
        q[j.idx_q] = math.cos(value)
        q[j.idx_q + 1] = math.sin(value)
    elif j.nq == 1:
        q[j.idx_q] = value
    elif value != 0.0:
        sys.exit(f"pin_reference: cannot lock {model.names[jid]} (nq = {j.nq}) at {value}")


if __name__ == "__main__":
    main()
