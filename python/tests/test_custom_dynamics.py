"""SafetyFilter over Python dynamics and barriers: the port of the Rust example
`examples/wall_double_integrator.rs` must reproduce its numbers, the relative
degree is derived, and callback errors come out as themselves."""

from __future__ import annotations

import re
import subprocess

import numpy as np
import pytest

import drcbf
from _support import REPO


class DoubleIntegrator:
    """ẋ = (v, 0) + (0, I) u, state (pₓ, p_y, vₓ, v_y), |u_i| ≤ 2."""

    state_dim = 4
    input_dim = 2
    input_bounds = ([-2.0, -2.0], [2.0, 2.0])

    def f(self, x):
        return np.array([x[2], x[3], 0.0, 0.0])

    def g(self, x):
        g = np.zeros((4, 2))
        g[2, 0] = 1.0
        g[3, 1] = 1.0
        return g

    def jac_f(self, x):
        j = np.zeros((4, 4))
        j[0, 2] = 1.0
        j[1, 3] = 1.0
        return j


class SingleIntegrator:
    """ẋ = u in the plane, |u_i| ≤ 1; input_bounds as a method."""

    state_dim = 2
    input_dim = 2

    def input_bounds(self):
        return ([-1.0, -1.0], [1.0, 1.0])

    def f(self, x):
        return np.zeros(2)

    def g(self, x):
        return np.eye(2)

    def jac_f(self, x):
        return np.zeros((2, 2))


class Wall:
    """h(x, w) = pₓ − (at − w): safe while h ≤ 0 (the wall may be closer)."""

    name = "wall"
    noise_dim = 1
    noise_entry = "additive"

    def __init__(self, at=1.0, n=4):
        self.at = at
        self.n = n

    def value(self, x, w):
        return x[0] - (self.at - w[0])

    def gradient(self, x, w):
        g = np.zeros(self.n)
        g[0] = 1.0
        return g

    def hessian(self, x, w):
        return np.zeros((self.n, self.n))


class WallWithoutHessian:
    name = "wall"

    def __init__(self, n):
        self.n = n

    def value(self, x, w):
        return x[0] - (1.0 - w[0])

    def gradient(self, x, w):
        g = np.zeros(self.n)
        g[0] = 1.0
        return g


def wall_filter(dynamics=None, barrier=None, **kw):
    args = dict(
        kind="ho-dr-cbf",
        measure="wasserstein-ball",
        alpha=0.95,
        epsilon=0.01,
        n_samples=200,
        noise=drcbf.Noise.gaussian(0.0, 0.05),
        gains=[(2.0, 2.0)],
        seed=7,
    )
    args.update(kw)
    return drcbf.SafetyFilter(dynamics or DoubleIntegrator(), [barrier or Wall()], **args)


def closed_loop(filt, model, steps=600, dt=0.01):
    """The Rust example's loop: PD pull to pₓ = 3 through the wall, RK4 as
    drcbf::dynamics::rk4_step writes it (same operation order)."""

    def xdot(x, u):
        return model.f(x) + model.g(x) @ u

    x = np.zeros(4)
    closest = np.inf
    for k in range(steps):
        u_nom = np.array([2.0 * (3.0 - x[0]) - 2.0 * x[2], -2.0 * x[1] - 2.0 * x[3]])
        u, _ = filt.step(x, u_nom, t=k * dt)
        k1 = xdot(x, u)
        k2 = xdot(x + k1 * (0.5 * dt), u)
        k3 = xdot(x + k2 * (0.5 * dt), u)
        k4 = xdot(x + k3 * dt, u)
        x = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
        closest = min(closest, 1.0 - x[0])
    return closest, x


RUST_EXAMPLE = REPO / "target" / "debug" / "examples" / "wall_double_integrator"
# What the Rust computation gives at full precision (the lead's run of this same
# loop, identical to the binary's printed 0.3020 / 0.6975 at 4 decimals).
CLOSEST_FULL = 0.30200955626249504
LINE = re.compile(r"closest approach (\d+\.\d{4}) m, final pₓ = (-?\d+\.\d{4}) m")


def rust_example_numbers():
    """(closest, final pₓ) as the prebuilt Rust example prints them; the doc
    comment's "it printed 0.302 m" and the lead's 4-decimal run as a fallback
    when the example binary has not been built (cargo is not run here)."""
    if RUST_EXAMPLE.is_file():
        out = subprocess.run([str(RUST_EXAMPLE)], capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        m = LINE.search(out.stdout)
        assert m, out.stdout
        return m.group(1), m.group(2)
    return "0.3020", "0.6975"  # fallback: the values the example printed


def test_double_integrator_reproduces_the_rust_example():
    filt = wall_filter()
    assert filt.relative_degree == 2  # derived: ∇h·g = 0, ∇(L_f h)·g ≠ 0
    assert filt.kind == "ho-dr-cbf"
    closest, x = closed_loop(filt, DoubleIntegrator())
    want_closest, want_px = rust_example_numbers()
    assert f"{closest:.4f}" == want_closest
    assert f"{x[0]:.4f}" == want_px
    assert closest == pytest.approx(CLOSEST_FULL, abs=1e-9)
    # the risk margin: CVaR tail ≈ 0.10 m plus ε/(1 − α) = 0.2 m
    assert closest > 0.25


def test_relative_degree_is_derived():
    assert wall_filter(SingleIntegrator(), Wall(n=2), kind="dr-cbf").relative_degree == 1
    assert wall_filter(DoubleIntegrator(), Wall(), kind="ho-dr-cbf").relative_degree == 2
    with pytest.raises(ValueError, match="needs relative degree 1"):
        wall_filter(DoubleIntegrator(), Wall(), kind="dr-cbf")
    with pytest.raises(ValueError, match="is for relative degree 2"):
        wall_filter(SingleIntegrator(), Wall(n=2), kind="ho-dr-cbf")


def test_dict_barrier_with_python_dynamics():
    f = drcbf.SafetyFilter(
        SingleIntegrator(),
        [{"kind": "circle", "name": "o", "centre": [1.0, 1.0], "radius": 0.5}],
        kind="dr-cbf",
        noise=drcbf.Noise.gaussian(0.0, 0.05),
    )
    assert f.obstacles == ["o"] and f.relative_degree == 1
    x = np.array([0.2, 0.3])
    u, info = f.step(x, [1.0, 1.0])
    assert info.h[0] == pytest.approx(0.25 - (0.8**2 + 0.7**2), abs=1e-12)
    # h = ρ² − ‖p − c‖² + w
    r = drcbf.risk(f.samples(), measure="wasserstein-ball", alpha=0.95, epsilon=0.01, h=info.h[0])
    assert info.risk[0] == r.value


def test_general_noise_barrier_in_python():
    class UncertainCentre:
        name = "centre"
        noise_dim = 2
        noise_entry = "general"
        c = np.array([1.0, 0.2])
        r = 0.3

        def value(self, x, w):
            d = x[:2] - (self.c + w)
            return self.r**2 - d @ d

        def gradient(self, x, w):
            return -2.0 * (x[:2] - (self.c + w))

        def hessian(self, x, w):  # not needed at relative degree 1, but see test_relative_degree_one_needs_no_hessian
            return -2.0 * np.eye(2)

    f = drcbf.SafetyFilter(
        SingleIntegrator(), [UncertainCentre()], kind="dr-cbf", measure="cvar", alpha=0.9, n_samples=30,
        noise=drcbf.Noise.gaussian(0.0, 0.1),
    )
    x = np.array([0.5, 0.1])
    u, info = f.step(x, [0.5, 0.0])
    s = f.samples()
    assert s.shape == (60,)  # N × noise_dim, flat
    c = [UncertainCentre().value(x, w) for w in s.reshape(-1, 2)]
    assert info.risk[0] == pytest.approx(drcbf.risk(c, measure="cvar", alpha=0.9).value, abs=1e-14)
    assert info.h[0] == pytest.approx(0.09 - (0.25 + 0.01), abs=1e-14)


# --- errors from callbacks ----------------------------------------------------------


class Boom(Exception):
    pass


class Switchable(DoubleIntegrator):
    """A double integrator whose callbacks misbehave once `mode` is set."""

    mode = None

    def f(self, x):
        if self.mode == "raise":
            raise Boom("f exploded at the step")
        if self.mode == "f-shape":
            return np.zeros(3)
        return super().f(x)

    def g(self, x):
        if self.mode == "g-shape":
            return np.zeros((4, 3))
        return super().g(x)


def test_exception_in_f_at_a_step_propagates():
    d = Switchable()
    filt = wall_filter(d)
    d.mode = "raise"
    with pytest.raises(Boom, match="^f exploded at the step$"):
        filt.step(np.zeros(4), [1.0, 0.0])
    d.mode = None  # the filter is usable again, the error is not kept
    u, info = filt.step(np.zeros(4), [1.0, 0.0])
    assert info.status == "optimal"


def test_exception_in_f_at_construction_propagates():
    # Was a bug: the relative-degree probe in the constructor calls f, g, jac_f and the
    # barrier's hessian; an exception there is swallowed (turned into NaN) and the
    # constructor raises a misleading ValueError instead:
    #   "invalid filter setting `obstacle` = wall: the input enters neither ∇h·g nor
    #    ∇(L_f h)·g at the probe states: relative degree > 2 (or h constant) is not
    #    supported"
    # (filter.rs: `Core::new(..).py()?` returns before `raise_pending()`).
    class Raising(DoubleIntegrator):
        def f(self, x):
            raise Boom("f exploded")

    with pytest.raises(Boom, match="^f exploded$"):
        wall_filter(Raising())


def test_wrong_shape_at_a_step_names_the_callback():
    d = Switchable()
    filt = wall_filter(d)
    d.mode = "g-shape"
    with pytest.raises(ValueError, match=r"^g\(\) returned shape \(4, 3\), expected \(4, 2\)$"):
        filt.step(np.zeros(4), [1.0, 0.0])
    d.mode = "f-shape"
    with pytest.raises(ValueError, match=r"^f\(\) returned 3 values, expected 4$"):
        filt.step(np.zeros(4), [1.0, 0.0])


def test_wrong_shape_g_at_construction_names_g():
    # Was a bug: same cause as above: a g() of the wrong shape met by the constructor's
    # probe gives the "relative degree > 2" ValueError, which does not name g.
    class WrongG(DoubleIntegrator):
        def g(self, x):
            return np.zeros((4, 3))

    with pytest.raises(ValueError, match=r"g\(\) returned shape \(4, 3\), expected \(4, 2\)"):
        wall_filter(WrongG())


def test_missing_hessian_at_relative_degree_two_names_hessian():
    # Was a bug: with no `hessian` at relative degree 2 the constructor gives the
    # "relative degree > 2 (or h constant)" ValueError; the message written for
    # this case ("barrier `wall` has no method `hessian(x, w)`, which this filter
    # needs ...") is kept aside and lost.
    # (With derivatives="none"; by default the Hessian is derived instead.)
    with pytest.raises(ValueError, match=r"has no method `hessian\(x, w\)`"):
        wall_filter(DoubleIntegrator(), WallWithoutHessian(4), derivatives="none")
    f = wall_filter(DoubleIntegrator(), WallWithoutHessian(4))
    assert f.derivatives["wall"]["hessian"] != "user"


def test_relative_degree_one_needs_no_hessian():
    # Was a bug: the docs say the hessian is needed by the high-order filters (relative
    # degree 2), but a dr-cbf at relative degree 1 over a barrier without one is
    # refused at construction: "barrier `wall` has no method `hessian(x, w)`, which
    # this filter needs (relative degree 2 or a high-order kind)" — the constructor's
    # probe asks for ∇²h whatever the degree.
    f = wall_filter(SingleIntegrator(), WallWithoutHessian(2), kind="dr-cbf")
    u, info = f.step([0.5, 0.0], [1.0, 0.0])
    assert f.relative_degree == 1 and info.status == "optimal"


def test_g_returned_as_a_transpose():
    # Was a bug: a g() that returns an F-contiguous array (here the transpose of a 2×4
    # array, as `B.T` often is) is read in memory order: the filter sees a
    # scrambled g and refuses the model ("relative degree > 2"). arrays.rs::matrix
    # copies `as_slice()`, which rust-numpy also grants for F-contiguous arrays.
    class TransposedG(DoubleIntegrator):
        def g(self, x):
            return np.array([[0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]).T

    closest, x = closed_loop(wall_filter(TransposedG()), DoubleIntegrator(), steps=50)
    ref_closest, ref_x = closed_loop(wall_filter(), DoubleIntegrator(), steps=50)
    assert closest == ref_closest and (x == ref_x).all()


def test_exception_in_barrier_value_propagates():
    class BadWall(Wall):
        def value(self, x, w):
            raise KeyError("no such wall")

    f = wall_filter(barrier=BadWall())
    with pytest.raises(KeyError, match="no such wall"):
        f.step(np.zeros(4), [1.0, 0.0])


def test_bad_dynamics_and_barrier_objects():
    class NoStateDim:
        input_dim = 2
        input_bounds = ([-1.0, -1.0], [1.0, 1.0])

        def f(self, x):
            return np.zeros(2)

        def g(self, x):
            return np.eye(2)

        def jac_f(self, x):
            return np.zeros((2, 2))

    with pytest.raises(ValueError, match="^dynamics has no `state_dim`$"):
        drcbf.SafetyFilter(NoStateDim(), [Wall(n=2)])
    with pytest.raises(ValueError, match=r"^dynamics needs a method `f\(x\)`$"):
        drcbf.SafetyFilter(object(), [Wall(n=2)])

    class BadBounds(SingleIntegrator):
        input_bounds = ([1.0, -1.0], [-1.0, 1.0])

    with pytest.raises(ValueError, match=r"^input_bounds: lo\[0\] = 1 > hi\[0\] = -1$"):
        drcbf.SafetyFilter(BadBounds(), [Wall(n=2)])

    class NoValue:
        def gradient(self, x, w):
            return np.zeros(2)

    with pytest.raises(ValueError, match=r"^barrier 0 needs a method `value\(x, w\)`$"):
        drcbf.SafetyFilter(SingleIntegrator(), [NoValue()])

    class TwoDimAdditive(Wall):
        noise_dim = 2

    with pytest.raises(ValueError, match='say noise_entry = "general"'):
        drcbf.SafetyFilter(SingleIntegrator(), [TwoDimAdditive(n=2)])
    with pytest.raises(ValueError, match="at least one barrier"):
        drcbf.SafetyFilter(SingleIntegrator(), [])
    with pytest.raises(ValueError, match=r"^barriers\[0\]: unknown variant `circl`"):
        drcbf.SafetyFilter(SingleIntegrator(), [{"kind": "circl", "name": "o", "centre": [1.0, 1.0], "radius": 0.5}])
    with pytest.raises(ValueError, match="obstacle.radius"):
        drcbf.SafetyFilter(SingleIntegrator(), [{"kind": "circle", "name": "o", "centre": [1.0, 1.0], "radius": -0.5}])


def test_bad_filter_settings_at_construction():
    with pytest.raises(ValueError, match="^unknown filter kind `foo`"):
        wall_filter(kind="foo")
    with pytest.raises(ValueError, match="^unknown measure `foo`"):
        wall_filter(measure="foo")
    with pytest.raises(ValueError, match=r"^sampling `x` \(per-step or per-episode\)$"):
        wall_filter(sampling="x")
    with pytest.raises(ValueError, match="`n_samples` = 0"):
        wall_filter(n_samples=0)
    with pytest.raises(ValueError, match="give one pair for all obstacles or one per obstacle"):
        wall_filter(gains=[(1.0, 1.0), (2.0, 2.0)])


def test_alpha_out_of_range_at_construction():
    # Was a bug: SafetyFilter(..., alpha=2) is accepted; the first step then raises
    # RuntimeError("risk layer, obstacle `wall`: invalid parameter `alpha` = 2: must
    # lie in (0, 1)"). A bad setting should be a ValueError from the constructor.
    with pytest.raises(ValueError, match="alpha"):
        wall_filter(alpha=2.0)


def test_a_complex_result_of_f_is_a_type_error_naming_the_method():
    # numpy's __float__ dropped the imaginary part with a warning: the filter ran on
    # the real part.
    class Complex(DoubleIntegrator):
        def f(self, x):
            return np.array([x[2], x[3], 0.0, 0.0]) + 1e-3j

    wall = {"kind": "circle", "name": "o", "centre": [2.0, 0.0], "radius": 0.5}
    # The relative-degree probe calls f at construction, so either call may raise.
    with pytest.raises(TypeError, match=r"f\(\)'s result must hold real numbers"):
        f = drcbf.SafetyFilter(Complex(), [wall], kind="cbf")
        f.step(np.array([0.0, 0.0, 0.5, 0.0]), np.zeros(2))
