"""Runs the parts of scripts/bench-python, each in its own process, prints the table and
writes target/drcbf-bench/python-block.md (the wrapper puts it into the docs).

    python run.py [--calls N] [--risk-repeats N] [--cvx-repeats N] [--skip-drcbf]

Exit status: 0 when every part ran (a missed target is reported, not an error),
2 when a part could not run (its figures are then shown as not measured), 3 when
the drcbf extension is a dev-profile build (debug assertions), unless
--allow-debug-build.
"""
import argparse
import json
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import common as C  # noqa: E402


def run_part(script, out, *args):
    path = C.OUT / out
    if path.exists():
        path.unlink()
    cmd = [sys.executable, os.path.join(HERE, script), str(path)] + [str(a) for a in args]
    print(f"bench-python: {script} {' '.join(str(a) for a in args)}", flush=True)
    proc = subprocess.run(cmd, cwd=C.ROOT)
    if proc.returncode != 0 or not path.exists():
        print(f"bench-python: {script} failed (exit {proc.returncode})", file=sys.stderr)
        return None
    return json.loads(path.read_text())


def yes(ok):
    return "–" if ok is None else ("met" if ok else "**missed**")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--calls", type=int, default=20000, help="timed steps per filter case")
    ap.add_argument("--risk-repeats", type=int, default=20, help="timed drcbf.risk batch calls")
    ap.add_argument("--cvx-repeats", type=int, default=3, help="timed cvxpylayers batch calls")
    ap.add_argument("--skip-drcbf", action="store_true", help="no drcbf wheel: other sides only")
    ap.add_argument("--allow-debug-build", action="store_true",
                    help="exit 0 even if the drcbf extension is a dev-profile build")
    a = ap.parse_args()
    C.OUT.mkdir(parents=True, exist_ok=True)
    load = os.getloadavg()[0]

    d = None if a.skip_drcbf else run_part("part_drcbf.py", "python-drcbf.json",
                                           a.calls, a.risk_repeats)
    cb = run_part("part_cbfpy.py", "python-cbfpy.json", a.calls)
    cv = run_part("part_cvxpylayers.py", "python-cvxpylayers.json", a.cvx_repeats)

    f = C.fmt_ns
    rows, notes = [], []

    # 1. Python vs Rust, DR-CBF step.
    if d:
        py, ru = d["dr_cbf"]["python"], d["dr_cbf"]["rust"]
        limit = 2 * ru["p50_ns"] + 2000
        ok = py["p50_ns"] <= limit
        rows.append(("DR-CBF step (dubins, wasserstein-ball, N = 100), `f.step` from Python "
                     "vs `SafetyFilter::step` timed in Rust",
                     f"{f(py['p50_ns'])} (p99 {f(py['p99_ns'])})",
                     f"Rust {f(ru['p50_ns'])} (p99 {f(ru['p99_ns'])})",
                     f"{py['p50_ns'] / ru['p50_ns']:.3g}× (Python p50 / Rust p50)",
                     f"Python p50 ≤ 2 × Rust p50 + 2 µs = {f(limit)}", yes(ok)))
        notes.append(f"The crossing alone, `f.time_steps(x, u_nom, 0)` (x and u_nom converted, "
                     f"an empty array returned): p50 {f(d['dr_cbf']['crossing']['p50_ns'])}.")
    else:
        rows.append(("DR-CBF step from Python vs in Rust", "not measured", "–", "–",
                     "Python p50 ≤ 2 × Rust p50 + 2 µs", "–"))

    # 2. Vanilla CBF vs CBFpy.
    if cb:
        cp50 = cb["jitted_device_arrays"]["p50_ns"]
        cmp = (f"CBFpy ElastiQP, jitted: {f(cp50)} (p99 "
               f"{f(cb['jitted_device_arrays']['p99_ns'])}); numpy in/out "
               f"{f(cb['jitted_numpy_io']['p50_ns'])}")
        if d:
            dp = d["cbf"]["lean"]
            ratio = cp50 / dp["p50_ns"]
            n100 = d["cbf_n100"]
            notes.append(f"The vanilla CBF's row uses h(x, 0) only; its samples feed the observed-risk "
                         f"diagnostic, so it is timed with N = 1 (CBFpy computes no risk; the input is "
                         f"the same at any N). At the scenario's N = 100 the step is "
                         f"{f(n100['python']['p50_ns'])} from Python, {f(n100['rust']['p50_ns'])} in Rust "
                         f"({cp50 / n100['python']['p50_ns']:.3g}× faster than CBFpy).")
            notes.append(f"The vanilla CBF from Python through `f.step` (the input and a StepInfo): "
                         f"p50 {f(d['cbf']['python']['p50_ns'])} ({cp50 / d['cbf']['python']['p50_ns']:.3g}× "
                         f"faster than CBFpy); the table's figure is the lean `f.filter` (the input only, "
                         f"as CBFpy's call returns).")
            rows.append(("Vanilla CBF step (dubins, min-norm, N = 1), `f.filter` from Python",
                         f"{f(dp['p50_ns'])} (p99 {f(dp['p99_ns'])}); Rust "
                         f"{f(d['cbf']['rust']['p50_ns'])}", cmp,
                         f"{ratio:.3g}× (CBFpy p50 / drcbf p50)", "drcbf ≥ 5× faster", yes(ratio >= 5)))
            du = np.max(np.abs(np.array(d["cbf"]["u"]) - np.array(cb["u"])))
            notes.append(f"CBF inputs at the timed state: drcbf {np.round(d['cbf']['u'], 6).tolist()}, "
                         f"CBFpy {np.round(cb['u'], 6).tolist()}, max |Δu| = {du:.1e} "
                         f"(each against an exact numpy solve of the QP: drcbf "
                         f"{d['cbf']['max_abs_diff_vs_reference']:.1e}, CBFpy "
                         f"{cb['max_abs_diff_vs_reference']:.1e}).")
        else:
            rows.append(("Vanilla CBF step (dubins, min-norm, N = 1), from Python", "not measured",
                         cmp, "–", "drcbf ≥ 5× faster", "–"))
            notes.append(f"CBFpy's input at the timed state {np.round(cb['u'], 6).tolist()}, "
                         f"max |Δu| = {cb['max_abs_diff_vs_reference']:.1e} against an exact "
                         "numpy solve of the QP.")
    else:
        rows.append(("Vanilla CBF step vs CBFpy", "–", "CBFpy part failed", "–",
                     "drcbf ≥ 5× faster", "–"))

    # 3. Risk + gradients vs cvxpylayers.
    if cv:
        cw = cv["median_wall_ns"]
        cmp = (f"cvxpylayers (JAX, batched, diffcp/SCS): {f(cw)} per batch, "
               f"{f(cw / cv['batch'])} per set")
        S = C.risk_samples()
        cvals = np.load(C.OUT / "python-cvxpylayers-values.npy")
        cgrads = np.load(C.OUT / "python-cvxpylayers-grads.npy")
        if d:
            dw = d["risk"]["median_wall_ns"]
            ratio = cw / dw
            rows.append(("`drcbf.risk` value + gradients, 1000 sample sets × N = 100 "
                         "(wasserstein-ball, α = 0.95, ε = 0.01, no support)",
                         f"{f(dw)} per batch, {f(dw / cv['batch'])} per set", cmp,
                         f"{ratio:.4g}× (cvxpylayers / drcbf)", "drcbf ≥ 1000× faster",
                         yes(ratio >= 1000)))
            rp = d["risk_program"]
            rows.append(("the same on drcbf's program path (`path=\"program\"`: the LP on "
                         "Clarabel, weights from its duals)",
                         f"{f(rp['median_wall_ns'])} per batch", "cvxpylayers as above",
                         f"{cw / rp['median_wall_ns']:.4g}× (cvxpylayers / drcbf)",
                         "reported", "–"))
            notes.append(f"drcbf's program path against the closed form: max |value diff| = "
                         f"{rp['max_abs_value_diff_vs_closed_form']:.1e}, max |weight diff| = "
                         f"{rp['max_abs_weight_diff_vs_closed_form']:.1e}.")
            dv = np.load(C.OUT / "python-drcbf-values.npy")
            dg = np.load(C.OUT / "python-drcbf-weights.npy")
            gd = np.abs(dg - cgrads).max(axis=1)
            notes.append(f"Risk agreement over the 1000 sets: max |value drcbf − cvxpylayers| = "
                         f"{np.max(np.abs(dv - cvals)):.1e}; max |∂R/∂c drcbf − cvxpylayers| = "
                         f"{gd.max():.1e}, with {int((gd > 1e-6).sum())} sets above 1e-6 "
                         f"(median set {np.median(gd):.1e}).")
        else:
            rows.append(("`drcbf.risk` value + gradients, 1000 × 100", "not measured", cmp,
                         "–", "drcbf ≥ 1000× faster", "–"))
        notes.append(f"cvxpylayers against the closed form CVaR_α + Kε (numpy): max |value diff| = "
                     f"{cv['max_abs_value_diff_vs_closed_form']:.1e}, max |gradient diff| = "
                     f"{cv['max_abs_grad_diff_vs_closed_form']:.1e} with "
                     f"{cv['sets_grad_diff_above_1e-6']} sets above 1e-6"
                     + (f"; drcbf.risk: {d['risk']['max_abs_value_diff_vs_closed_form']:.1e} and "
                        f"{d['risk']['max_abs_weight_diff_vs_closed_form']:.1e}" if d else "")
                     + ".")
        notes.append(f"CPU time per batch: cvxpylayers {np.median(cv['cpu_s']):.1f} s over "
                     f"{f(cw)} wall (diffcp's thread pool, {cv['diffcp_threads']} threads)"
                     + (f"; drcbf.risk {np.median(d['risk']['cpu_s']) * 1e3:.1f} ms over "
                        f"{f(d['risk']['median_wall_ns'])} wall" if d else "") + ".")
    else:
        rows.append(("risk + gradients vs cvxpylayers", "–", "cvxpylayers part failed", "–",
                     "drcbf ≥ 1000× faster", "–"))

    # 4. Python-callback dynamics, two obstacles.
    if d:
        bi = d["dr_cbf"]
        cbf_jit = cb["jitted_device_arrays"] if cb else None
        labels = {
            "callback": "DR-CBF step (N = 100, 2 obstacles), dynamics + barriers as Python "
                        "callbacks with hand-written numpy derivatives (f, g, jac_f; value, "
                        "gradient, hessian), from Python",
            "callback_eval": "the same with the dynamics' fused `eval(x) -> (f, g, jac_f)`",
            "callback_jax": "the same from f, g and h(x, w) only in jax.numpy "
                            "(∂f/∂x, ∇h, ∇²h by JAX, jit-compiled)",
        }
        for key, label in labels.items():
            pc = d[key]
            p50 = pc["python"]["p50_ns"]
            cmp = (f"CBFpy jitted (1 obstacle) {f(cbf_jit['p50_ns'])} (p99 {f(cbf_jit['p99_ns'])}); "
                   if cbf_jit else "") + f"built-in unicycle from Python {f(bi['python']['p50_ns'])}"
            rows.append((label,
                         f"{f(p50)} (p99 {f(pc['python']['p99_ns'])}); "
                         f"Rust-timed {f(pc['rust']['p50_ns'])} (p99 {f(pc['rust']['p99_ns'])})",
                         cmp, f"{p50 / bi['python']['p50_ns']:.2f}× built-in",
                         "p50 ≤ 30 µs", yes(p50 <= 30_000)))
            du = np.max(np.abs(np.array(pc["u"]) - np.array(bi["u"])))
            notes.append(f"`{key}`: first step against the built-in one-obstacle filter (both seed 1; "
                         f"the second obstacle's row is inactive): max |Δu| = {du:.1e}; "
                         f"derivatives {pc['derivatives']}.")
    else:
        rows.append(("DR-CBF step with Python-callback dynamics", "not measured", "–", "–",
                     "p50 ≤ 30 µs", "–"))

    vers = {}
    for part in (d, cb, cv):
        if part:
            vers.update(part["versions"])
    machine = C.machine()
    head = (f"Machine: {machine} (1-min load average {load:.2f} at the start, "
            f"{os.getloadavg()[0]:.2f} at the end). "
            f"Per-call percentiles over {a.calls} timed calls after 1 000 warm-up calls; "
            f"batch figures are medians of {a.risk_repeats} (drcbf) and {a.cvx_repeats} "
            "(cvxpylayers) batch calls; regenerate with `scripts/bench-python`.")
    table = ["| figure | drcbf | compared with | ratio | target | met |",
             "|---|---|---|---|---|---|"]
    table += ["| " + " | ".join(r) + " |" for r in rows]
    ver = "Versions: " + ", ".join(f"{k} {v}" for k, v in sorted(vers.items())) + "."
    differs = [
        "What differs between the compared problems:",
        "- CBFpy: its ElastiQP backend solves only the ℓ1-relaxed QP "
        "`min ‖u − u_des‖² + Σ pᵢtᵢ, Gu − t ≤ h, t ≥ 0` (barrier row penalty 1e3, input box "
        "rows 1e5, CBFpy's defaults; tolerance 1e-6 as in its demos), so the box and the "
        "barrier row are soft; drcbf solves the hard QP (box and row exact) by its active "
        "set and relaxes the row (penalty M(σ² + σ), M = 1e4) only if the hard QP is "
        "infeasible. CBFpy's barrier is "
        "h = ‖r − c‖² − ρ² ≥ 0 with α(h) = 4h, the negation of drcbf's h ≤ 0 with κ₁ = 4: "
        "the same row. CBFpy's time is the jitted call with jax arrays in and "
        "`block_until_ready`, its best case; drcbf's is `f.step` with numpy in and out "
        "(including its StepInfo).",
        "- cvxpylayers: the same LP as drcbf's program for the ball without support "
        "(docs/math.md), solved by SCS at its default tolerances through diffcp (the default "
        "cvxpylayers solver), all 1000 sets in one batched layer call, gradient by "
        "`jax.vjp` of λε + η + mean(s) through the layer; drcbf evaluates the closed form "
        "CVaR_α + Kε with its exact dual weights. With α = 0.95 and N = 100 the tail holds "
        "exactly 5 samples, so η is not unique (any point between the 5th and 6th largest "
        "sample): the value is unique, but diffcp's derivative at such a degenerate LP "
        "solution may split a weight between the two (the count of sets above 1e-6 above).",
    ]
    if cb:
        mu = cb["row_multiplier"]
        differs[1] += (f" At the timed state the hard QP's barrier-row multiplier is {mu:.3g} "
                       "(exact numpy solve), "
                       + ("below CBFpy's penalty 1e3, so its ℓ1 relaxation is exact there."
                          if mu < 1e3 else "not below CBFpy's penalty 1e3: its relaxation "
                          "is not exact there."))
    debug = bool(d and d.get("extension_debug_assertions"))
    if debug:
        head = ("**The drcbf extension measured here was built with debug assertions (a "
                "dev-profile build, not the `wheel` profile of `pip install ./python`): its "
                "figures are not release figures.** " + head)
    block = "\n".join([head, "", *table, "", *notes, "", ver, "", *differs]) + "\n"
    (C.OUT / "python-block.md").write_text(block)
    print()
    print(block)
    if debug and not a.allow_debug_build:
        print(f"bench-python: {d['extension']} is a dev-profile build (debug assertions); "
              "rebuild the wheel in release (the `wheel` profile) before publishing",
              file=sys.stderr)
        return 3
    return 0 if (d or a.skip_drcbf) and cb and cv else 2


if __name__ == "__main__":
    sys.exit(main())
