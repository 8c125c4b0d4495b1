"""Figure 2, CBFpy's side: the dubins vanilla CBF QP as a CBFpy CBFConfig, solved by
its jitted ElastiQP backend. Run in its own process (jax is imported here only).

    python part_cbfpy.py OUT.json CALLS
"""
import os

# CBFpy's recommended CPU settings (cbfpy/__init__.py warns without them).
os.environ.setdefault("JAX_ENABLE_X64", "1")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import importlib.metadata as md
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common as C  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from cbfpy import CBF, CBFConfig  # noqa: E402


class DubinsConfig(CBFConfig):
    """drcbf's `dubins` problem in CBFpy's terms.

    Dynamics: the paper's unicycle, ż = f(z) + g(z)u with f = 0, g = R(θ) ⊕ 1, z = (x, y, θ),
    u = (v_x, v_y, ω) in [-2, 2] × [-2, 2] × [-3, 3].
    Barrier: CBFpy's h ≥ 0 is safe, so h_1 = ‖r − c‖² − ρ² = −h_drcbf, with
    alpha(h) = κ₁h: the row Lgh u ≥ −Lfh − κ₁h is drcbf's ∇h·g u ≤ −∇h·f − κ₁h.
    Objective: CBFpy's default P = 2I, q = −2u_des, i.e. min ‖u − u_des‖² (drcbf min-norm).
    """

    def __init__(self):
        super().__init__(
            n=3,
            m=3,
            u_min=C.U_LO,
            u_max=C.U_HI,
            relax_qp=True,  # ElastiQP has no hard form
            backend="elastiqp",
            solver_tol=1e-6,  # as CBFpy's own ElastiQP demos
        )

    def f(self, z, *args, **kwargs):
        return jnp.zeros(3)

    def g(self, z, *args, **kwargs):
        c, s = jnp.cos(z[2]), jnp.sin(z[2])
        return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def h_1(self, z, *args, **kwargs):
        d = z[:2] - jnp.asarray(C.OBSTACLE_CENTRE)
        return jnp.array([d @ d - C.RHO**2])

    def alpha(self, h, *args, **kwargs):
        return C.KAPPA1 * h


def main():
    out, calls = sys.argv[1], int(sys.argv[2])
    t0 = time.perf_counter()
    cfg = DubinsConfig()
    cbf = CBF.from_config(cfg)
    z = jnp.asarray(C.X_TEST)
    u_des = jnp.asarray(C.U_NOM)
    u = np.asarray(cbf.safety_filter(z, u_des).block_until_ready())
    compile_s = time.perf_counter() - t0

    # Best case for CBFpy: inputs already jax arrays, output left on the device.
    dev = C.time_calls(lambda: cbf.safety_filter(z, u_des).block_until_ready(),
                       calls, warmup=1000)
    # As a Python caller with numpy state would use it: numpy in, numpy out.
    xn, un = C.X_TEST.copy(), C.U_NOM.copy()
    npy = C.time_calls(lambda: np.asarray(cbf.safety_filter(xn, un)),
                       calls, warmup=1000)

    ref, mu = C.reference_cbf_input(C.X_TEST, C.U_NOM)
    C.write_json(out, {
        "jitted_device_arrays": C.percentiles_ns(dev),
        "jitted_numpy_io": C.percentiles_ns(npy),
        "first_call_compile_s": compile_s,
        "u": u.tolist(),
        "u_reference": ref.tolist(),
        "row_multiplier": mu,
        "max_abs_diff_vs_reference": float(np.max(np.abs(u - ref))),
        "penalties": list(cfg.constraint_relaxation_penalties),
        "solver_tol": cfg.solver_tol,
        "versions": {p: md.version(p) for p in ("cbfpy", "elastiqp", "jax", "jaxlib", "numpy")},
        "jax_devices": [str(d) for d in jax.devices()],
    })


if __name__ == "__main__":
    main()
