"""Noise laws: seeded sampling, distribution functions, moments, the exact W1 to
samples against a numeric integral, the DKW radius and the calibration of ε."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import integrate, stats

import drcbf
from drcbf import Noise

LAWS = {
    "gaussian": (Noise.gaussian(0.1, 0.05), stats.norm(0.1, 0.05)),
    "laplace": (Noise.laplace(0.0, 0.1), stats.laplace(0.0, 0.1)),
    "student_t": (Noise.student_t(3.0, 0.02, 0.1), stats.t(3.0, 0.02, 0.1)),
    "uniform": (Noise.uniform(-0.2, 0.3), stats.uniform(-0.2, 0.5)),
    "mixture": (Noise.mixture(0.0, 0.05, 0.3, 0.1, 0.2), None),
}


def mixture_cdf(t):
    return 0.8 * stats.norm.cdf(t, 0.0, 0.05) + 0.2 * stats.norm.cdf(t, 0.3, 0.1)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_sampling_is_seeded(name):
    law, _ = LAWS[name]
    a = law.sample(1000, seed=11)
    b = law.sample(1000, seed=11)
    c = law.sample(1000, seed=12)
    assert a.shape == (1000,) and a.dtype == np.float64
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # one stream: the first draws of a longer request are the shorter request
    np.testing.assert_array_equal(law.sample(10, seed=11), a[:10])
    assert law.sample(0).shape == (0,)


def test_sample_stream_is_the_filters():
    # "the same stream as the filter's sampler for that seed"
    class SingleIntegrator:
        state_dim = 2
        input_dim = 2
        input_bounds = ([-1.0, -1.0], [1.0, 1.0])

        def f(self, x):
            return np.zeros(2)

        def g(self, x):
            return np.eye(2)

        def jac_f(self, x):
            return np.zeros((2, 2))

    law = Noise.gaussian(0.0, 0.1)
    f = drcbf.SafetyFilter(
        SingleIntegrator(),
        [{"kind": "circle", "name": "o", "centre": [1.0, 0.0], "radius": 0.3}],
        noise=law,
        n_samples=7,
        seed=3,
    )
    f.step([0.0, 0.0], [0.5, 0.0])
    np.testing.assert_array_equal(f.samples(), law.sample(7, seed=3))


@pytest.mark.parametrize("name", sorted(LAWS))
def test_distribution_functions_against_scipy(name):
    law, ref = LAWS[name]
    t = np.linspace(-0.4, 0.6, 41)
    cdf = law.cdf(t)
    assert isinstance(cdf, np.ndarray) and cdf.shape == t.shape
    want = mixture_cdf(t) if ref is None else ref.cdf(t)
    np.testing.assert_allclose(cdf, want, atol=1e-12)
    np.testing.assert_allclose(law.sf(t), 1 - want, atol=1e-12)
    if ref is not None:
        inside = (t > -0.2) & (t < 0.3) if name == "uniform" else np.ones_like(t, bool)
        np.testing.assert_allclose(law.pdf(t)[inside], ref.pdf(t)[inside], rtol=1e-10)
    # scalars in, floats out
    assert isinstance(law.cdf(0.05), float)
    assert law.cdf(0.05) == law.cdf(np.array([0.05]))[0]
    assert law.cdf(0.05) == pytest.approx(float(mixture_cdf(0.05) if ref is None else ref.cdf(0.05)), abs=1e-12)


@pytest.mark.parametrize("name", sorted(LAWS))
def test_quantile_inverts_cdf(name):
    law, _ = LAWS[name]
    u = np.array([1e-6, 0.01, 0.05, 0.3, 0.5, 0.77, 0.95, 0.999])
    q = law.quantile(u)
    np.testing.assert_allclose(law.cdf(q), u, rtol=1e-7, atol=1e-12)
    t = np.array([-0.05, 0.0, 0.1, 0.2])
    np.testing.assert_allclose(law.quantile(law.cdf(t)), t, atol=1e-7)


def test_quantile_outside_the_unit_interval():
    # Was a bug: quantile(u) is defined for 0 < u < 1 (its docstring), but u = 1.5 or
    # u = −0.5 answers ±inf silently, as if it were a valid tail quantile. It should
    # refuse it (ValueError) or answer NaN.
    law = Noise.gaussian(0.0, 1.0)
    for u in (1.5, -0.5):
        try:
            q = law.quantile(u)
        except ValueError:
            continue
        assert math.isnan(q), f"quantile({u}) = {q}"


@pytest.mark.parametrize(
    "name,mean,std",
    [
        ("gaussian", 0.1, 0.05),
        ("laplace", 0.0, math.sqrt(2) * 0.1),
        ("student_t", 0.02, 0.1 * math.sqrt(3.0)),
        ("uniform", 0.05, 0.5 / math.sqrt(12)),
        ("mixture", 0.06, math.sqrt(0.8 * 0.05**2 + 0.2 * (0.1**2 + 0.3**2) - 0.06**2)),
    ],
)
def test_moments(name, mean, std):
    law, _ = LAWS[name]
    assert law.mean == pytest.approx(mean, abs=1e-15)
    assert law.std == pytest.approx(std, rel=1e-12)
    s = law.sample(200_000, seed=5)
    se = std / math.sqrt(len(s))
    assert abs(s.mean() - mean) < 5 * se
    if name != "student_t":  # ν = 3: the sample std converges too slowly
        assert s.std() == pytest.approx(std, rel=0.02)


def test_student_t_without_a_mean():
    with pytest.raises(ValueError, match="dof"):
        Noise.student_t(1.0)
    t = Noise.student_t(1.5)
    assert math.isinf(t.std)


def w1_numeric(law_cdf, law_sf, samples, support=None):
    """∫ |F(t) − F̂_N(t)| dt by quadrature between the sorted samples (and, with a
    support, of the law clamped onto it: F = 0 below lo, 1 from hi on)."""
    s = np.sort(np.asarray(samples, float))
    n = len(s)
    total = 0.0
    opts = dict(epsabs=1e-13, epsrel=1e-11, limit=200)
    if support is None:
        total += integrate.quad(law_cdf, -np.inf, s[0], **opts)[0]
        total += integrate.quad(law_sf, s[-1], np.inf, **opts)[0]
    else:
        lo, hi = support
        total += integrate.quad(law_cdf, lo, s[0], **opts)[0]
        total += integrate.quad(law_sf, s[-1], hi, **opts)[0]
    for i in range(n - 1):
        if s[i + 1] > s[i]:
            level = (i + 1) / n
            total += integrate.quad(lambda t: abs(law_cdf(t) - level), s[i], s[i + 1], **opts)[0]
    return total


@pytest.mark.parametrize("name", ["gaussian", "laplace", "student_t", "mixture"])
def test_w1_to_samples_against_quadrature(name):
    law, _ = LAWS[name]
    # samples from another law: a real distance
    samples = Noise.gaussian(0.05, 0.08).sample(25, seed=2)
    got = drcbf.w1_to_samples(law, samples)
    want = w1_numeric(law.cdf, law.sf, samples)
    assert got == pytest.approx(want, abs=1e-9)
    assert got > 0


def test_w1_to_samples_with_support_against_quadrature():
    law, _ = LAWS["gaussian"]
    support = (-0.05, 0.2)
    samples = np.clip(Noise.gaussian(0.05, 0.08).sample(25, seed=2), *support)
    got = drcbf.w1_to_samples(law, samples, support=support)
    want = w1_numeric(law.cdf, law.sf, samples, support=support)
    assert got == pytest.approx(want, abs=1e-9)
    assert got != pytest.approx(drcbf.w1_to_samples(law, samples), abs=1e-6)


def test_w1_to_samples_of_a_point_mass():
    # one sample at the law's median: W1 = E|X − m| = σ·sqrt(2/π) for a Gaussian
    law = Noise.gaussian(0.3, 0.2)
    assert drcbf.w1_to_samples(law, [0.3]) == pytest.approx(0.2 * math.sqrt(2 / math.pi), rel=1e-10)


def test_w1_between_laws():
    a, b = Noise.gaussian(0.0, 0.05), Noise.gaussian(0.2, 0.05)
    assert a.w1(b) == pytest.approx(0.2, abs=1e-12)  # a translation
    c = Noise.laplace(0.0, 0.1)
    want = integrate.quad(lambda t: abs(a.cdf(t) - c.cdf(t)), -3, 3, points=[0.0], limit=200)[0]
    assert a.w1(c) == pytest.approx(want, abs=1e-7)
    assert a.w1(a) == 0.0


@pytest.mark.parametrize("n,confidence,support", [(100, 0.95, (-0.5, 0.5)), (7, 0.9, (-1.0, 3.0)), (1000, 0.99, (0.0, 0.1))])
def test_dkw_radius(n, confidence, support):
    d = support[1] - support[0]
    want = d * math.sqrt(math.log(2 / (1 - confidence)) / (2 * n))
    assert drcbf.dkw_radius(n, confidence, support) == pytest.approx(want, rel=1e-14)


def test_dkw_radius_refuses_bad_arguments():
    with pytest.raises(ValueError, match="confidence"):
        drcbf.dkw_radius(10, 1.0, (-1, 1))
    with pytest.raises(ValueError, match="support"):
        drcbf.dkw_radius(10, 0.9, (1, -1))
    with pytest.raises(ValueError, match="n ≥ 1"):
        drcbf.dkw_radius(0, 0.9, (-1, 1))
    with pytest.raises(ValueError, match="support"):
        drcbf.dkw_radius(10, 0.9, None)


def test_calibrate():
    law = Noise.gaussian(0.0, 0.1)
    c = drcbf.calibrate(law, 50, confidence=0.9, support=(-0.5, 0.5), reps=300, seed=4)
    assert set(c) == {"n", "confidence", "measured", "median", "dkw", "reps", "seed"}
    assert (c["n"], c["confidence"], c["reps"], c["seed"]) == (50, 0.9, 300, 4)
    assert c["measured"] >= c["median"] > 0
    assert c["dkw"] == pytest.approx(drcbf.dkw_radius(50, 0.9, (-0.5, 0.5)), rel=1e-14)
    assert c["dkw"] > c["measured"]  # DKW is conservative
    assert drcbf.calibrate(law, 50, confidence=0.9, support=(-0.5, 0.5), reps=300, seed=4) == c
    # the same quantiles, measured here from our own seeded sets
    w1 = np.array([drcbf.w1_to_samples(law, law.sample(50, seed=1000 + k)) for k in range(300)])
    assert c["median"] == pytest.approx(np.median(w1), rel=0.15)
    assert c["measured"] == pytest.approx(np.quantile(w1, 0.9), rel=0.15)
    assert drcbf.calibrate(law, 50, reps=50)["dkw"] is None


@pytest.mark.parametrize("name", sorted(LAWS))
def test_to_dict_from_json_round_trip(name):
    law, _ = LAWS[name]
    d = law.to_dict()
    assert d["kind"] == law.kind
    back = Noise.from_json(json.dumps(d))
    assert back == law
    assert Noise.from_json(law.to_json()) == law
    assert back.to_dict() == d


def test_to_dict_fields():
    assert Noise.gaussian(0.1, 0.05).to_dict() == {"kind": "gaussian", "mean": 0.1, "std": 0.05}
    assert Noise.laplace(0.0, 0.1).to_dict() == {"kind": "laplace", "mean": 0.0, "scale": 0.1}
    assert Noise.student_t(3.0, 0.0, 0.1).to_dict() == {"kind": "student-t", "mean": 0.0, "scale": 0.1, "dof": 3.0}
    assert Noise.uniform(-0.2, 0.3).to_dict() == {"kind": "uniform", "lo": -0.2, "hi": 0.3}
    assert Noise.mixture(0.0, 0.05, 0.3, 0.1, 0.2).to_dict() == {
        "kind": "mixture",
        "mean1": 0.0,
        "std1": 0.05,
        "mean2": 0.3,
        "std2": 0.1,
        "weight": 0.2,
    }


@pytest.mark.parametrize("name", sorted(LAWS))
def test_repr_evaluates_back(name):
    law, _ = LAWS[name]
    r = repr(law)
    assert r.startswith(f"Noise.{name}(")
    assert eval(r, {"Noise": Noise}) == law


def test_equality():
    assert Noise.gaussian(0, 1) == Noise.gaussian(0.0, 1.0)
    assert Noise.gaussian(0, 1) != Noise.gaussian(0, 2)
    assert Noise.gaussian(0, 1) != Noise.laplace(0, 1)
