"""Runs the sides of scripts/bench-learning, each in its own process, prints the
table and writes target/drcbf-bench/learning-block.md (docs/results.md) and
learning-summary.md (docs/learning.md); the wrapper puts them into the docs.

    python run.py [--repeats N] [--cvx-repeats N] [--skip-drcbf] [--allow-debug-build]

Exit status: 0 when every side ran (a missed target is reported, not an error),
2 when a side could not run, 3 when the drcbf extension is a dev-profile build
(debug assertions), unless --allow-debug-build.
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.dont_write_bytecode = True  # no __pycache__ in scripts/
sys.path.insert(0, HERE)
import common as C  # noqa: E402


def run_part(script, side, repeats):
    path = C.OUT / f"learning-{side}.json"
    for p in (path, path.with_suffix(".npz")):
        if p.exists():
            p.unlink()
    cmd = [sys.executable, os.path.join(HERE, script), str(path), str(repeats)]
    print(f"bench-learning: {script} {repeats}", flush=True)
    proc = subprocess.run(cmd, cwd=C.ROOT)
    if proc.returncode != 0 or not path.exists():
        print(f"bench-learning: {script} failed (exit {proc.returncode})", file=sys.stderr)
        return None
    res = json.loads(path.read_text())
    res["arrays"] = dict(np.load(path.with_suffix(".npz")))
    return res


def agreement(peer, ref):
    """Per row: max |Δ VJP| / max |VJP of ref| (the VJP w.r.t. x and u_nom), and max |Δu|."""
    a = np.concatenate([peer["arrays"]["vjp_x"], peer["arrays"]["vjp_u"]], axis=1)
    b = np.concatenate([ref["arrays"]["vjp_x"], ref["arrays"]["vjp_u"]], axis=1)
    rel = np.max(np.abs(a - b), axis=1) / np.maximum(np.max(np.abs(b), axis=1), 1e-9)
    du = np.max(np.abs(peer["arrays"]["u"] - ref["arrays"]["u"]))
    return {
        "max_rel": float(rel.max()),
        "median_rel": float(np.median(rel)),
        "rows_above_1e-3": int((rel > 1e-3).sum()),
        "max_abs_du": float(du),
    }


def yes(ok):
    return "–" if ok is None else ("met" if ok else "**missed**")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=20, help="timed batches of drcbf and qpax")
    ap.add_argument("--cvx-repeats", type=int, default=3, help="timed batches of cvxpylayers")
    ap.add_argument("--skip-drcbf", action="store_true")
    ap.add_argument("--allow-debug-build", action="store_true")
    a = ap.parse_args()
    C.OUT.mkdir(parents=True, exist_ok=True)
    load0 = os.getloadavg()[0]
    d = None if a.skip_drcbf else run_part("part_drcbf.py", "drcbf", a.repeats)
    q = run_part("part_qpax.py", "qpax", a.repeats)
    cv = run_part("part_cvxpylayers.py", "cvxpylayers", a.cvx_repeats)
    load1 = os.getloadavg()[0]

    f = C.fmt_ns
    B = C.BATCH
    rows = []
    ref = d if d is not None else q

    def line(name, r, target, how):
        if r is None:
            rows.append(f"| {name} | not measured | – | – | – | {how} |")
            return None
        t = r["median_wall_ns"]
        ratio = t / d["median_wall_ns"] if d is not None else None
        agr = agreement(r, ref) if ref is not None and r is not ref else None
        agr_s = (
            f"max {agr['max_rel']:.1e}, median {agr['median_rel']:.1e} ({agr['rows_above_1e-3']} rows > 1e-3); "
            f"max abs Δu {agr['max_abs_du']:.1e}"
            if agr
            else "(reference)"
        )
        met = None if ratio is None or target is None else ratio >= target
        ratio_s = "–" if ratio is None else f"{ratio:,.1f}×"
        tgt = "" if target is None else f" (target ≥ {target}×: {yes(met)})"
        rows.append(f"| {name} | {f(t)} | {f(t / B)} | {ratio_s}{tgt} | {agr_s} | {how} |")
        return {"ratio": ratio, "agreement": agr, "met": met}

    out = {}
    out["drcbf"] = line("drcbf `step_batch(..., jacobians=True, theta=False)` + VJP (numpy)", d, None,
                        "one call: the risk closed form, the QP (active set), the KKT Jacobians; exact")
    out["qpax"] = line("qpax `jax.jit(jax.vmap(fwd+VJP))`", q, 10,
                       "the QP only (risk weights given), PDIP to 1e-5, derivative of the relaxed QP (κ = 1e-3)")
    out["cvxpylayers"] = line("cvxpylayers (JAX): risk LP layer + QP layer, `jax.vjp`", cv, 100,
                              "2 000 LPs + 1 000 QPs per batch, diffcp/SCS default tolerances, batched calls")
    if d and d.get("with_theta_median_wall_ns"):
        tw = d["with_theta_median_wall_ns"]
        rows.append(
            f"| drcbf `step_batch(..., jacobians=True)`: ∂u*/∂θ too ({d['n_parameters']} parameters) | {f(tw)} | {f(tw / B)} | "
            f"{tw / d['median_wall_ns']:.2f}× | (the same ∂u*/∂x, ∂u*/∂u_nom) | the forward and all three Jacobians, no VJP |"
        )
    jl = d.get("jax_layer") if d else None
    if jl:
        ratio = jl["median_wall_ns"] / d["median_wall_ns"]
        rows.append(
            f"| drcbf through `drcbf.jax.filter_layer` (`jax.vjp` of `jax.vmap(layer)`) | {f(jl['median_wall_ns'])} | "
            f"{f(jl['median_wall_ns'] / B)} | {ratio:.2f}× | max abs Δ vs the direct call: u {jl['max_abs_diff_u']:.1e}, "
            f"VJP {jl['max_abs_diff_vjp']:.1e} | one `step_batch` call with Jacobians plus JAX's dispatch |"
        )
    head = [
        "| side | forward + backward, batch of 1 000 (median) | per step | time / drcbf's | VJP agreement with drcbf (relative, per row) | what is timed |",
        "|---|---|---|---|---|---|",
    ]
    machine = C.machine()
    debug = bool(d and d.get("extension_debug_assertions"))
    lines = []
    if debug:
        lines += ["**The drcbf extension measured here was built with debug assertions (a dev-profile build): "
                  "its figures are not the release wheel's.**", ""]
    lines += head + rows + [""]
    notes = [
        f"Machine: {machine} (1-min load average {load0:.2f} at the start, {load1:.2f} at the end), no GPU. "
        f"Command: `scripts/bench-learning` (release wheel, Cargo profile `wheel`). Medians of {a.repeats} (drcbf, qpax) "
        f"and {a.cvx_repeats} (cvxpylayers) batches after one warm-up batch (qpax: after its compiling call"
        + (f", {q['first_call_ns'] / 1e9:.1f} s" if q else "") + ").",
        "The problem (scripts/bench_learning/common.py): the unicycle, 2 circle obstacles (h = ρ² − ‖r − c‖² + w), "
        "N = 100 samples per obstacle and row, the worst-case CVaR over the W1 ball (α = 0.95, ε = 0.01, no support), "
        "the min-norm QP with the input box, κ₁ = 4; 1 000 states 0.4–0.6 m outside a rim (R < 0 at both) with nominal inputs toward "
        "the goal; backward = the VJP vᵀ∂u*/∂x, vᵀ∂u*/∂u_nom for one random cotangent v.",
    ]
    if d:
        notes.append(
            f"drcbf: forward alone {f(d['forward_median_wall_ns'])} per batch; rows with an active barrier row "
            f"{d['active_rows']} of {B}"
            + ("" if not d.get("rows_flagged") else "; rows per sensitivity flag: "
               + ", ".join(f"{k} {v}" for k, v in d["rows_flagged"].items()))
            + ("" if not d.get("x_column_sources") else f"; ∂u*/∂x columns: {', '.join(d['x_column_sources'])}")
            + f"; CPU {np.median(d['cpu_s']):.3f} s per batch."
        )
        fd = d.get("vjp_vs_central_differences")
        if fd:
            notes.append(
                f"drcbf's VJP against central differences of `f.step` (h = 1e-6) on the first {fd['rows'] + fd['skipped']} rows: "
                f"max relative difference {fd['max_rel']:.1e}, median {fd['median_rel']:.1e}"
                + (f" ({fd['skipped']} rows skipped: their active set changes within ±h)" if fd["skipped"] else "") + "."
            )
    if cv:
        notes.append(f"cvxpylayers: CPU {np.median(cv['cpu_s']):.1f} s per batch over {f(cv['median_wall_ns'])} wall (diffcp's thread pool).")
    if q:
        notes.append(f"qpax: CPU {np.median(q['cpu_s']):.3f} s per batch (XLA on {os.cpu_count()} cores).")
    vers = {}
    for r in (d, q, cv):
        if r:
            vers.update(r["versions"])
    notes.append("Versions: " + ", ".join(f"{k} {v}" for k, v in sorted(vers.items())) + ".")
    block = "\n".join(lines + notes) + "\n"
    print()
    print(block)
    (C.OUT / "learning-block.md").write_text(block)
    summary = "\n".join(head + rows) + f"\n\n{machine}; `scripts/bench-learning`; details in [results.md](docs/results.md#learning-through-the-filter-scriptsbench-learning).\n"
    (C.OUT / "learning-summary.md").write_text(summary)
    C.write_json(C.OUT / "learning-summary.json", {k: v for k, v in out.items()})
    if d is None or q is None or cv is None:
        return 2
    if debug and not a.allow_debug_build:
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
