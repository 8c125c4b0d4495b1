"""A drcbf safety filter in front of your own controller.

The robot is the paper's Dubins car (unicycle): state (x, y, θ), input the
body-frame velocities (v_x, v_y, ω), ẋ = R(θ)(v_x, v_y), θ̇ = ω. The filter is
the built-in `dubins` scenario's DR-CBF (its obstacle of radius 0.4 at
(1.6, 1.4), its noise model, N = 100 samples, the sample-maximum risk),
with the QP objective switched to `min-norm`: stay as close as possible to
*your* input. (The scenario's own objective is the paper's CLF toward its goal,
which does not use the nominal input at all.)

Your policy is a hand-written go-to-goal controller: 1 m/s straight at
(3, 3), which runs through the obstacle. The script integrates the unicycle in
Python (RK4, 100 Hz), once with the policy alone and once filtered, and checks
that the policy alone hits the obstacle, that the filtered robot never comes
within the obstacle's radius, and that it still reaches the goal; it exits 1
otherwise.

Run: python filter_your_policy.py
"""

import sys

import numpy as np

import drcbf

GOAL = np.array([3.0, 3.0])
CENTRE, RADIUS = np.array([1.6, 1.4]), 0.4
DT = 0.01


def policy(x):
    """Go to the goal: a world-frame velocity towards it (at most 1 m/s),
    turned into the body frame; the heading is steered back to 0."""
    to_goal = GOAL - x[:2]
    v_world = to_goal / max(np.linalg.norm(to_goal), 1.0)
    c, s = np.cos(x[2]), np.sin(x[2])
    v_body = np.array([c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1]])
    return np.array([v_body[0], v_body[1], -2.0 * x[2]])


def unicycle(x, u):
    c, s = np.cos(x[2]), np.sin(x[2])
    return np.array([c * u[0] - s * u[1], s * u[0] + c * u[1], u[2]])


def rk4(x, u, dt):
    k1 = unicycle(x, u)
    k2 = unicycle(x + 0.5 * dt * k1, u)
    k3 = unicycle(x + 0.5 * dt * k2, u)
    k4 = unicycle(x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def drive(filt=None, seconds=10.0):
    x = np.zeros(3)
    closest, interventions = np.inf, 0
    for k in range(int(seconds / DT)):
        u = policy(x)
        if filt is not None:
            u_safe, info = filt.step(x, u, t=k * DT)
            if info.status == "fallback":
                print(f"step {k}: the filter fell back ({info.reason})", file=sys.stderr)
            interventions += not np.allclose(u_safe, u, atol=1e-9)
            u = u_safe
        x = rk4(x, u, DT)
        closest = min(closest, np.linalg.norm(x[:2] - CENTRE) - RADIUS)
        if np.linalg.norm(x[:2] - GOAL) < 0.1:
            return x, closest, (k + 1) * DT, interventions
    return x, closest, None, interventions


def main():
    filt = drcbf.SafetyFilter.from_scenario("dubins", set={"qp.objective": "min-norm"})
    print(filt)
    x0, closest0, t0, _ = drive()
    print(f"policy alone: closest clearance {closest0:+.3f} m" + (f", goal at {t0:.2f} s" if t0 else ""))
    x1, closest1, t1, n = drive(filt)
    print(
        f"filtered:     closest clearance {closest1:+.3f} m, the filter changed {n} inputs, "
        + (f"goal at {t1:.2f} s" if t1 else f"no goal (ended at {np.round(x1, 3).tolist()})")
    )
    ok = closest0 < 0 and closest1 > 0 and t1 is not None
    if not ok:
        print("expected: the policy alone enters the obstacle, the filtered robot never does and reaches the goal", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
