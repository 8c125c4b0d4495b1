"""The risk layer on your own data: every measure of one numpy sample set,
then a batch of sets in one call.

Think of `w` as measured errors of a safety constraint h(x, w) = h + w ≤ 0
(here h = −0.4: 0.4 of margin), e.g. 200 observed disturbances. `drcbf.risk`
gives R = ρ(h + w_1, …, h + w_N), the weights π_m = ∂R/∂c_m (which samples
the risk rests on) and ∂R/∂ε. The script checks the orderings that must hold
— mean ≤ CVaR ≤ worst-case CVaR over the ball, CVaR ≤ sample maximum, the ball
adds exactly ε/(1 − α) without a support and never exceeds h + hi with one —
and that the batch call equals one call per row; it exits 1 if any fails.

Run: python risk_of_your_samples.py
"""

import sys

import numpy as np

import drcbf

failures = []


def check(ok, what):
    if not ok:
        failures.append(what)
        print(f"FAILED: {what}", file=sys.stderr)


rng = np.random.default_rng(2024)
# Heavy-tailed data: Student-t errors of scale 0.05, clipped to a known support.
support = (-0.5, 0.5)
w = np.clip(0.05 * rng.standard_t(4.0, size=200), *support)
h, alpha, eps, lam = -0.4, 0.95, 0.01, 1.0

print(f"N = {len(w)} samples, h = {h}, α = {alpha}, ε = {eps}, support = {support}")
results = {}
for measure in drcbf.MEASURES:
    needs_support = measure in ("wasserstein-penalty", "paper-case2")
    r = drcbf.risk(w, measure=measure, alpha=alpha, epsilon=eps, lam=lam, h=h, support=support if needs_support else None)
    results[measure] = r
    top = np.argsort(r.weights)[::-1][:3]
    print(
        f"  {measure:20s} R = {r.value:+.6f}   ∂R/∂ε = {r.d_epsilon:6.2f}   "
        f"VaR = {r.var:+.4f}   weight on {np.count_nonzero(r.weights):3d} samples (largest at {top.tolist()})"
    )
ball_on_support = drcbf.risk(w, measure="wasserstein-ball", alpha=alpha, epsilon=eps, h=h, support=support)
print(f"  {'ball on the support':20s} R = {ball_on_support.value:+.6f}")

mean, cvar, worst, ball = (results[m].value for m in ("mean", "cvar", "worst", "wasserstein-ball"))
check(mean <= cvar <= worst, "mean ≤ CVaR ≤ max")
check(abs(ball - (cvar + eps / (1 - alpha))) < 1e-12, "ball = CVaR + ε/(1 − α) without a support")
check(ball_on_support.value <= h + support[1] + 1e-12, "ball on the support ≤ h + hi")
check(abs(results["wasserstein-penalty"].value - cvar) < 1e-9, "penalty with λ = 1 is the CVaR")
check(abs(results["cvar"].weights.sum() - 1) < 1e-12, "CVaR weights sum to 1")
# The closed forms against the convex programs (Clarabel):
for m in ("cvar", "wasserstein-ball"):
    p = drcbf.risk(w, measure=m, alpha=alpha, epsilon=eps, h=h, path="program")
    check(abs(p.value - results[m].value) < 1e-7, f"{m}: closed form = program")

# A batch: 1000 sets of 50 samples each, one row per set, in one call (the GIL
# is released while Rust evaluates them).
sets = np.clip(0.05 * rng.standard_t(4.0, size=(1000, 50)), *support)
b = drcbf.risk(sets, measure="wasserstein-ball", alpha=alpha, epsilon=eps, h=h, support=support)
print(
    f"batch of {sets.shape[0]} sets of {sets.shape[1]}: R from {b.value.min():+.4f} to {b.value.max():+.4f}, "
    f"{np.mean(b.value > 0):.1%} of the sets say unsafe (R > 0)"
)
rows = [drcbf.risk(s, measure="wasserstein-ball", alpha=alpha, epsilon=eps, h=h, support=support).value for s in sets[:20]]
check(np.array_equal(b.value[:20], rows), "batch = row by row")
check(b.weights.shape == sets.shape, "one weight per sample")

sys.exit(1 if failures else 0)
