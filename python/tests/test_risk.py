"""drcbf.risk: values against independent linear programs (scipy's HiGHS),
sensitivities against finite differences, the batch form against the 1-D form,
and the command line's `drcbf risk --format json` on the same samples."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

import drcbf
from _support import run_cli, write_samples


def test_cvar_of_three_samples():
    r = drcbf.risk([0.1, 0.2, 0.3], measure="cvar", alpha=0.5)
    # β = 0.5, k = βN = 1.5: the largest sample gets 1/k, the next (k − 1)/k.
    assert r.value == pytest.approx(0.3 * 2 / 3 + 0.2 * 1 / 3, abs=1e-15)
    assert r.value == 0.26666666666666666
    np.testing.assert_allclose(r.weights, [0.0, 1 / 3, 2 / 3], atol=1e-15)
    assert r.d_epsilon == 0.0
    assert r.var == 0.2
    assert r.nonunique is False
    assert isinstance(r.value, float) and isinstance(r.weights, np.ndarray)


def test_docstring_example_of_risk():
    # The docstring's example, evaluated: its printed output must be what the call gives.
    doc = [l.strip() for l in drcbf.risk.__doc__.splitlines()]
    i = next(k for k, l in enumerate(doc) if l.startswith(">>> r = drcbf.risk("))
    ns = {"drcbf": drcbf}
    exec(doc[i][4:], ns)
    shown = doc[i + 1][4:].split("#")[0].strip()
    assert repr(eval(shown, ns)) == doc[i + 2]


def test_measure_names():
    assert drcbf.MEASURES == (
        "mean", "worst", "cvar", "paper-case2", "wasserstein-penalty", "wasserstein-ball",
        "gaussian", "moment", "conformal", "sample-var",
    )


def test_baselines_against_numpy():
    # Each baseline's value by its textbook formula, computed here with numpy/scipy.
    from scipy.stats import binom, norm

    rng = np.random.default_rng(26)
    w = rng.normal(0.0, 0.1, size=200)
    h, alpha, delta = -0.3, 0.9, 0.05
    c = h + w
    m, s = c.mean(), c.std()  # the empirical law's moments (population std)
    g = drcbf.risk(w, measure="gaussian", alpha=alpha, h=h)
    assert g.value == pytest.approx(m + norm.ppf(alpha) * s, abs=1e-12)
    # π = p (1 + z (c − m)/s): the derivative of m + z s in each sample.
    np.testing.assert_allclose(g.weights, (1 + norm.ppf(alpha) * (c - m) / s) / c.size, atol=1e-12)
    mo = drcbf.risk(w, measure="moment", alpha=alpha, h=h)
    assert mo.value == pytest.approx(m + math.sqrt(alpha / (1 - alpha)) * s, abs=1e-12)
    k = math.ceil((c.size + 1) * alpha)
    q = drcbf.risk(w, measure="conformal", alpha=alpha, h=h)
    assert q.value == np.sort(c)[k - 1]
    assert q.weights[np.argsort(c)[k - 1]] == 1.0
    # The least k with P(Bin(N, α) ≤ k − 1) ≥ 1 − δ.
    kv = next(j for j in range(1, c.size + 1) if binom.cdf(j - 1, c.size, alpha) >= 1 - delta)
    v = drcbf.risk(w, measure="sample-var", alpha=alpha, h=h, delta=delta)
    assert v.value == np.sort(c)[kv - 1]
    assert v.value >= q.value


def test_baselines_refuse_what_they_cannot_promise():
    with pytest.raises(ValueError, match="at least 19 samples"):
        drcbf.risk([0.1, 0.2, 0.3], measure="conformal", alpha=0.95)
    with pytest.raises(ValueError, match="no convex program"):
        drcbf.risk([0.1, 0.2, 0.3], measure="gaussian", path="program")
    with pytest.raises(ValueError, match="delta"):
        drcbf.risk(np.zeros(100), measure="sample-var", alpha=0.5, delta=1.5)
    with pytest.raises(ValueError, match="delta"):
        drcbf.risk([0.1, 0.2], measure="cvar", delta=0.0)


# --- independent programs -----------------------------------------------------


def cvar_lp(c, alpha, p=None):
    """Rockafellar–Uryasev: min η + K Σ p_m s_m, s_m ≥ c_m − η, s_m ≥ 0."""
    c = np.asarray(c, float)
    n = len(c)
    p = np.full(n, 1 / n) if p is None else np.asarray(p, float)
    k = 1 / (1 - alpha)
    obj = np.concatenate([[1.0], k * p])
    a = np.hstack([-np.ones((n, 1)), -np.eye(n)])  # c_m − η − s_m ≤ 0
    res = linprog(obj, A_ub=a, b_ub=-c, bounds=[(None, None)] + [(0, None)] * n, method="highs")
    assert res.status == 0, res.message
    return res.fun


def worst_case_cvar_lp(w, alpha, eps, h=0.0, support=None, p=None):
    """The worst-case CVaR_α of h + ξ over the type-1 Wasserstein ball of radius ε
    around the empirical law of ``w`` (ground metric |·|), on the support
    ``[lo, hi]`` if given, as Mohajerin Esfahani & Kuhn's finite LP (2018, Cor. 5.1)
    written here from scratch:

        sup_Q CVaR_α(Q) = inf_η  η + sup_Q E_Q[ℓ(ξ)],
        ℓ(ξ) = max_k (a_k ξ + b_k),  (a_1, b_1) = (0, 0),  (a_2, b_2) = (K, K(h − η)),

    and for the support Cξ ≤ d with C = (1, −1)ᵀ, d = (hi, −lo):

        inf  η + λε + Σ_i p_i s_i
        s.t. b_k + a_k w_i + γ_ikᵀ(d − C w_i) ≤ s_i,   |Cᵀγ_ik − a_k| ≤ λ,   γ_ik ≥ 0.

    Without a support the γ's are absent (so λ ≥ K). Variables:
    [η, λ, s_1..s_N, γ_i1⁺, γ_i1⁻, γ_i2⁺, γ_i2⁻ (i = 1..N)].
    """
    w = np.asarray(w, float)
    n = len(w)
    p = np.full(n, 1 / n) if p is None else np.asarray(p, float)
    kk = 1 / (1 - alpha)
    ng = 4 * n if support is not None else 0
    nv = 2 + n + ng
    obj = np.zeros(nv)
    obj[0], obj[1] = 1.0, eps
    obj[2 : 2 + n] = p
    rows, rhs = [], []
    pieces = [(0.0, 0.0, 0.0), (kk, kk * h, -kk)]  # (a_k, constant part of b_k, coefficient of η in b_k)
    for i in range(n):
        for k, (a, b0, b_eta) in enumerate(pieces):
            # b_k + a_k w_i + γ⁺(hi − w_i) + γ⁻(w_i − lo) − s_i ≤ 0
            r = np.zeros(nv)
            r[0] = b_eta
            r[2 + i] = -1.0
            if support is not None:
                lo, hi = support
                gp = 2 + n + 4 * i + 2 * k
                r[gp] = hi - w[i]
                r[gp + 1] = w[i] - lo
            rows.append(r)
            rhs.append(-(b0 + a * w[i]))
            # ±(γ⁺ − γ⁻ − a_k) ≤ λ
            for sign in (1.0, -1.0):
                r = np.zeros(nv)
                r[1] = -1.0
                if support is not None:
                    r[gp] = sign
                    r[gp + 1] = -sign
                rows.append(r)
                rhs.append(sign * a)
    bounds = [(None, None), (0, None)] + [(None, None)] * n + [(0, None)] * ng
    res = linprog(obj, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
    assert res.status == 0, res.message
    return res.fun


RNG = np.random.default_rng(20240517)
SETS = {
    "gauss37": RNG.normal(0.0, 0.1, 37),
    "laplace50": RNG.laplace(0.05, 0.1, 50),
    "uniform23": RNG.uniform(-0.4, 0.4, 23),
}


@pytest.mark.parametrize("name", sorted(SETS))
@pytest.mark.parametrize("alpha", [0.5, 0.9, 0.95])
def test_cvar_matches_rockafellar_uryasev_lp(name, alpha):
    w = SETS[name]
    r = drcbf.risk(w, measure="cvar", alpha=alpha, h=-0.3)
    assert r.value == pytest.approx(cvar_lp(w - 0.3, alpha), abs=1e-8)


@pytest.mark.parametrize("name", sorted(SETS))
@pytest.mark.parametrize("alpha,eps", [(0.9, 0.0), (0.9, 0.01), (0.95, 0.02), (0.5, 0.3)])
def test_wasserstein_ball_without_support(name, alpha, eps):
    w = SETS[name]
    r = drcbf.risk(w, measure="wasserstein-ball", alpha=alpha, epsilon=eps, h=0.2)
    lp = worst_case_cvar_lp(w, alpha, eps, h=0.2)
    # the closed form the docs state: CVaR_α + ε/(1 − α), CVaR from its own LP
    closed = cvar_lp(w + 0.2, alpha) + eps / (1 - alpha)
    assert lp == pytest.approx(closed, abs=1e-7)
    assert r.value == pytest.approx(lp, abs=1e-7)
    assert r.d_epsilon == pytest.approx(1 / (1 - alpha), rel=1e-12)


@pytest.mark.parametrize("name", sorted(SETS))
@pytest.mark.parametrize(
    "alpha,eps,support",
    [
        (0.9, 0.01, (-0.5, 0.5)),  # the cap h + hi does not bind
        (0.9, 0.05, (-0.5, 0.45)),  # it may
        (0.95, 0.2, (-0.6, 0.4)),  # it binds: R = h + hi
        (0.5, 0.08, (-0.45, 0.5)),
    ],
)
def test_wasserstein_ball_with_support_matches_esfahani_kuhn_lp(name, alpha, eps, support):
    w = SETS[name]
    w = np.clip(w, support[0], support[1])
    r = drcbf.risk(w, measure="wasserstein-ball", alpha=alpha, epsilon=eps, support=support, h=-0.1)
    lp = worst_case_cvar_lp(w, alpha, eps, h=-0.1, support=support)
    assert r.value == pytest.approx(lp, abs=1e-7)
    assert r.value <= -0.1 + support[1] + 1e-12


def test_wasserstein_ball_support_cap_binds():
    w = SETS["gauss37"]
    r = drcbf.risk(w, measure="wasserstein-ball", alpha=0.95, epsilon=0.2, support=(-0.6, 0.4))
    assert r.value == pytest.approx(0.4, abs=1e-12)
    assert r.d_epsilon == 0.0
    assert worst_case_cvar_lp(w, 0.95, 0.2, support=(-0.6, 0.4)) == pytest.approx(0.4, abs=1e-7)


def test_weighted_samples_match_lp():
    w = SETS["uniform23"]
    p = np.linspace(1.0, 3.0, len(w))
    p /= p.sum()
    r = drcbf.risk(w, measure="cvar", alpha=0.8, weights=p)
    assert r.value == pytest.approx(cvar_lp(w, 0.8, p), abs=1e-8)
    r = drcbf.risk(w, measure="wasserstein-ball", alpha=0.8, epsilon=0.03, weights=p, support=(-0.4, 0.4))
    assert r.value == pytest.approx(worst_case_cvar_lp(w, 0.8, 0.03, support=(-0.4, 0.4), p=p), abs=1e-7)


# --- closed forms against the programs -------------------------------------------


@pytest.mark.parametrize(
    "measure,kw",
    [
        ("cvar", dict(alpha=0.9)),
        ("cvar", dict(alpha=0.5)),
        ("wasserstein-ball", dict(alpha=0.9, epsilon=0.02)),
        ("wasserstein-ball", dict(alpha=0.95, epsilon=0.01, support=(-0.5, 0.5))),
        ("wasserstein-penalty", dict(alpha=0.9, lam=0.5, support=(-0.5, 0.5))),
        ("mean", dict()),
        ("worst", dict()),
    ],
)
@pytest.mark.parametrize("name", sorted(SETS))
def test_closed_form_equals_program(measure, kw, name):
    w = np.clip(SETS[name], -0.5, 0.5)
    a = drcbf.risk(w, measure=measure, h=0.1, **kw)
    b = drcbf.risk(w, measure=measure, h=0.1, path="program", **kw)
    assert a.value == pytest.approx(b.value, abs=1e-7)
    if not a.nonunique:
        np.testing.assert_allclose(a.weights, b.weights, atol=1e-6)


# --- sensitivities ----------------------------------------------------------------


@pytest.mark.parametrize(
    "measure,kw",
    [
        ("cvar", dict(alpha=0.9)),  # k = βN = 3.7: fractional
        ("cvar", dict(alpha=0.5)),
        ("wasserstein-ball", dict(alpha=0.95, epsilon=0.01)),
        ("wasserstein-ball", dict(alpha=0.9, epsilon=0.01, support=(-1.0, 1.0))),
        ("mean", dict()),
        ("worst", dict()),
    ],
)
def test_weights_are_finite_difference_derivatives(measure, kw):
    w = SETS["gauss37"]
    r = drcbf.risk(w, measure=measure, **kw)
    assert not r.nonunique
    d = 1e-7
    fd = np.empty_like(w)
    for m in range(len(w)):
        up, dn = w.copy(), w.copy()
        up[m] += d
        dn[m] -= d
        fd[m] = (drcbf.risk(up, measure=measure, **kw).value - drcbf.risk(dn, measure=measure, **kw).value) / (2 * d)
    np.testing.assert_allclose(r.weights, fd, atol=1e-6)
    # uncapped, every one of these measures has weights summing to 1
    assert r.weights.sum() == pytest.approx(1.0, abs=1e-12)
    assert (r.weights >= 0).all()


@pytest.mark.parametrize(
    "kw",
    [
        dict(alpha=0.95, epsilon=0.01),
        dict(alpha=0.9, epsilon=0.05, support=(-1.0, 1.0)),
        dict(alpha=0.95, epsilon=0.3, support=(-0.4, 0.4)),  # capped: ∂R/∂ε = 0
    ],
)
def test_d_epsilon_is_finite_difference_derivative(kw):
    w = SETS["gauss37"]
    r = drcbf.risk(w, measure="wasserstein-ball", **kw)
    d = 1e-6
    eps = kw["epsilon"]
    up = drcbf.risk(w, measure="wasserstein-ball", **{**kw, "epsilon": eps + d}).value
    dn = drcbf.risk(w, measure="wasserstein-ball", **{**kw, "epsilon": eps - d}).value
    assert r.d_epsilon == pytest.approx((up - dn) / (2 * d), abs=1e-6)


def test_h_shifts_the_value():
    w = SETS["laplace50"]
    a = drcbf.risk(w, measure="wasserstein-ball", alpha=0.9, epsilon=0.01)
    b = drcbf.risk(w, measure="wasserstein-ball", alpha=0.9, epsilon=0.01, h=-0.7)
    assert b.value == pytest.approx(a.value - 0.7, abs=1e-12)
    np.testing.assert_array_equal(a.weights, b.weights)


# --- batches ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "measure,kw",
    [
        ("cvar", dict(alpha=0.9)),
        ("wasserstein-ball", dict(alpha=0.95, epsilon=0.02, support=(-0.5, 0.5))),
        ("wasserstein-ball", dict(alpha=0.9, epsilon=0.02, path="program")),
        ("worst", dict()),
    ],
)
def test_batch_equals_row_by_row(measure, kw):
    rng = np.random.default_rng(7)
    m = np.clip(rng.normal(0, 0.15, (6, 40)), -0.5, 0.5)
    m[3, :5] = m[3, 5]  # ties in one row
    b = drcbf.risk(m, measure=measure, **kw)
    assert b.value.shape == (6,) and b.weights.shape == (6, 40)
    assert b.d_epsilon.shape == (6,) and b.var.shape == (6,) and b.nonunique.shape == (6,)
    assert b.nonunique.dtype == bool
    for i, row in enumerate(m):
        r = drcbf.risk(row, measure=measure, **kw)
        assert b.value[i] == r.value
        np.testing.assert_array_equal(b.weights[i], r.weights)
        assert b.d_epsilon[i] == r.d_epsilon
        assert (b.var[i] == r.var) or (math.isnan(b.var[i]) and math.isnan(r.var))
        assert bool(b.nonunique[i]) == r.nonunique


def test_batch_of_a_fortran_ordered_array():
    # Was a bug: a 2-D array that is F-contiguous (e.g. the transpose of an (N, sets)
    # array, or np.asfortranarray) is read in memory order, not row by row: each
    # "row" the Rust side sees is a mix of columns. arrays.rs::matrix takes
    # `as_slice()`, which numpy's crate also grants for F-contiguous arrays.
    rng = np.random.default_rng(0)
    m = rng.normal(size=(3, 5))
    c = drcbf.risk(m, measure="cvar", alpha=0.5).value
    f = drcbf.risk(np.asfortranarray(m), measure="cvar", alpha=0.5).value
    t = drcbf.risk(np.ascontiguousarray(m.T).T, measure="cvar", alpha=0.5).value
    np.testing.assert_array_equal(f, c)
    np.testing.assert_array_equal(t, c)


def test_lists_and_integer_arrays_are_accepted():
    a = drcbf.risk([1, 2, 3, 4], measure="cvar", alpha=0.5)
    b = drcbf.risk(np.array([1, 2, 3, 4], dtype=np.int32), measure="cvar", alpha=0.5)
    c = drcbf.risk(np.array([1.0, 2.0, 3.0, 4.0], dtype=np.float32), measure="cvar", alpha=0.5)
    assert a.value == b.value == c.value == 3.5
    assert drcbf.risk([[1, 2], [3, 5]], measure="mean").value.tolist() == [1.5, 4.0]


# --- the command line ---------------------------------------------------------------


CLI_CASES = [
    ("cvar", dict(alpha=0.9), []),
    ("cvar", dict(alpha=0.5, h=-0.25), []),
    ("wasserstein-ball", dict(alpha=0.95, epsilon=0.01), []),
    ("wasserstein-ball", dict(alpha=0.9, epsilon=0.05, support=(-0.5, 0.5), h=0.1), []),
    ("wasserstein-ball", dict(alpha=0.9, epsilon=0.02, path="program"), []),
    ("wasserstein-penalty", dict(alpha=0.9, lam=0.5, support=(-0.5, 0.5)), []),
    ("paper-case2", dict(alpha=0.95, lam=1.0, support=(-0.5, 0.5)), []),
    ("mean", dict(), []),
    ("worst", dict(), []),
]


def cli_args(measure, kw):
    args = ["risk", "--measure", measure, "--format", "json"]
    if "alpha" in kw:
        args += [f"--alpha={kw['alpha']!r}"]
    if "epsilon" in kw:
        args += [f"--epsilon={kw['epsilon']!r}"]
    if "lam" in kw:
        args += [f"--lambda={kw['lam']!r}"]
    if "h" in kw:
        args += [f"--h={kw['h']!r}"]
    if "support" in kw:
        lo, hi = kw["support"]
        args += [f"--support={lo!r},{hi!r}"]
    if "path" in kw:
        args += ["--path", kw["path"]]
    return args


@pytest.mark.parametrize("measure,kw,_", CLI_CASES)
def test_value_equals_cli_json(tmp_path, measure, kw, _):
    w = np.clip(SETS["laplace50"], -0.5, 0.5)
    f = write_samples(tmp_path / "w.txt", w)
    out = run_cli(cli_args(measure, kw) + ["--samples", f])
    assert out.returncode == 0, out.stderr
    doc = out.json()
    r = drcbf.risk(w, measure=measure, **kw)
    assert doc["measure"] == measure and doc["n"] == len(w)
    assert doc["path"] == kw.get("path", "closed-form")
    assert doc["value"] == r.value  # bit for bit
    assert doc["weights"] == r.weights.tolist()
    assert doc["nonunique"] == r.nonunique
    if doc.get("var") is None:
        assert math.isnan(r.var)
    else:
        assert doc["var"] == r.var
