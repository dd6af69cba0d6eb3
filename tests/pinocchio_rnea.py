"""Cross-check ergostream's Newton-Euler against Pinocchio on the exported URDF.

usage: python3 pinocchio_rnea.py MODEL.urdf CASES.json
CASES.json: {"gravity": [gx, gy, gz], "cases": [{"q": {frame: rad}, "qd": {...},
"qdd": {...}, "tau": {frame: N m}, "force": {frame: [N]}, "moment": {frame: [N m]}}]}
Prints the largest differences as JSON; exit status 1 when one exceeds 1e-9.
"""
import json
import sys
import time

import numpy as np
import pinocchio as pin

urdf, cases_path = sys.argv[1], sys.argv[2]
spec = json.load(open(cases_path))
model = pin.buildModelFromUrdf(urdf)
model.gravity.linear = np.array(spec["gravity"])
data = model.createData()

joint_of_frame = {}
for jid in range(1, model.njoints):
    name = model.names[jid]
    assert name.startswith("q_"), name
    joint_of_frame[name[2:]] = jid

worst = {"tau": 0.0, "force": 0.0, "moment": 0.0}
for case in spec["cases"]:
    q = np.zeros(model.nq)
    v = np.zeros(model.nv)
    a = np.zeros(model.nv)
    for frame, jid in joint_of_frame.items():
        j = model.joints[jid]
        q[j.idx_q] = case["q"][frame]
        v[j.idx_v] = case["qd"][frame]
        a[j.idx_v] = case["qdd"][frame]
    tau = pin.rnea(model, data, q, v, a)
    for frame, jid in joint_of_frame.items():
        j = model.joints[jid]
        worst["tau"] = max(worst["tau"], abs(tau[j.idx_v] - case["tau"][frame]))
        f = data.f[jid]
        worst["force"] = max(worst["force"], float(np.max(np.abs(f.linear - case["force"][frame]))))
        worst["moment"] = max(worst["moment"], float(np.max(np.abs(f.angular - case["moment"][frame]))))

start = time.perf_counter()
n = 20000
for _ in range(n):
    pin.rnea(model, data, q, v, a)
per_call_us = (time.perf_counter() - start) / n * 1e6

print(json.dumps({"njoints": model.njoints - 1, "cases": len(spec["cases"]), "worst": worst,
                  "pinocchio_rnea_us_per_call_from_python": per_call_us}))
sys.exit(0 if max(worst.values()) < 1e-9 else 1)
