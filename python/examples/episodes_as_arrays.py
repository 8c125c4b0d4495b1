"""MuJoCo episodes as numpy arrays.

`drcbf.run` runs the built-in `dubins` scenario (the paper's Sec. IV.A: a
Dubins car past a circular obstacle, simulated in MuJoCo) once per controller
on identical noise — here the vanilla CBF and the DR-CBF — and returns the
summary `drcbf run --summary` would write plus, per controller, the per-step
arrays: time (T,), state (T, 3), u and u_nom (T, 3), and per obstacle (T, J)
risk R, h, the world's violation probability p_true, the clearance, the slack
and the premise check.

The script prints each controller's minimum clearance computed from the
arrays next to the summary's, and the steps where P_true > 1 − α; it checks
that the two agree and that the DR-CBF keeps further away than the CBF, and
exits 1 otherwise.

Run: python episodes_as_arrays.py
"""

import sys

import numpy as np

import drcbf

result = drcbf.run("dubins", compare=["cbf", "dr-cbf"])
print(result)
ok = result.complete
for ep in result:
    s, m = ep.steps, ep.summary
    clearance = s["clearance"][:, 0]  # one obstacle
    k = int(np.argmin(clearance))
    above = (s["p_true"] > 1 - m["alpha"]).any(axis=1)
    print(
        f"{ep.controller:7s} {len(s['time'])} steps, outcome {m['outcome']}: min clearance {clearance[k]:.4f} m "
        f"at t = {s['time'][k]:.2f} s, (x, y) = ({s['state'][k, 0]:.3f}, {s['state'][k, 1]:.3f}); "
        f"summary min_clearance_m = {m['min_clearance_m']:.4f}; "
        f"P_true > 1 − α on {above.sum()} steps (summary: {m['steps_violating']}); max R = {s['risk'].max():+.4f}"
    )
    ok &= clearance.min() == m["min_clearance_m"] and int(above.sum()) == m["steps_violating"]

ok &= result["dr-cbf"].summary["min_clearance_m"] > result["cbf"].summary["min_clearance_m"] > 0
if not ok:
    print("the arrays and the summary disagree, or the DR-CBF did not keep further away", file=sys.stderr)
sys.exit(0 if ok else 1)
