"""Robots brought as their MJCF (robot = "mjcf"): the shipped scenario files run
from Python, as episodes and as a batch, with the DR filter keeping its distance."""

import pathlib

import numpy as np
import pytest

import drcbf

ROOT = pathlib.Path(__file__).resolve().parents[2]
CASES = [
    ("point-mass.toml", "point_mass.xml"),
    ("arm.toml", "two_link_arm.xml"),
]


def _paths(scenario, model):
    return ROOT / "scenarios" / scenario, ROOT / "models" / model


@pytest.mark.parametrize("scenario,model", CASES)
def test_mjcf_scenario_runs_from_python(scenario, model):
    path, mjcf = _paths(scenario, model)
    r = drcbf.run(path, compare=["cbf", "ho-dr-cbf"], set={"model": str(mjcf)})
    assert r.complete, r.summary
    cbf, dr = r["cbf"], r["ho-dr-cbf"]
    for e in (cbf, dr):
        assert e.summary["outcome"] == "goal", e.summary
        assert e.summary["collision_steps"] == 0
    assert dr.summary["steps_violating"] == 0
    assert cbf.summary["steps_violating"] > 0
    assert dr.summary["min_clearance_m"] > cbf.summary["min_clearance_m"]
    # The state is (qpos, qvel); the per-step clearance is the site's.
    steps = dr.steps
    assert steps["state"].shape[1] == 4
    assert np.nanmin(steps["clearance"]) == pytest.approx(dr.summary["min_clearance_m"])
    # The guarded point (the site) in the world, one row a step.
    point = steps["guarded_point"]
    assert point.shape == (len(steps["time"]), 3)
    assert np.isfinite(point).all()
    if scenario == "point-mass.toml":
        # The site is the body's origin, 0.1 m up, moved by the two slides.
        np.testing.assert_allclose(point[:, :2], steps["state"][:, :2], atol=1e-12)
        np.testing.assert_allclose(point[:, 2], 0.1, atol=1e-12)
    else:
        # The arm's end effector, at its links' reach from the shoulder.
        assert np.ptp(point[:, 0]) > 0.01 and np.ptp(point[:, 2]) < 1e-9


def test_mjcf_filter_from_a_scenario_file():
    path, mjcf = _paths("arm.toml", "two_link_arm.xml")
    f = drcbf.SafetyFilter.from_scenario(path, set={"model": str(mjcf)})
    assert (f.state_dim, f.input_dim, f.relative_degree) == (4, 2, 2)
    assert f.objective == "min-norm"
    u, info = f.step([-0.3, 1.2, 0.0, 0.0], [1.0, -1.0])
    assert u.shape == (2,) and info.status == "optimal"


def test_mjcf_scenario_in_a_batch(tmp_path):
    path, mjcf = _paths("point-mass.toml", "point_mass.xml")
    spec = {
        "name": "mjcf-batch",
        "scenarios": [str(path)],
        "filters": ["cbf", "ho-dr-cbf"],
        "measures": ["wasserstein-ball"],
        "epsilons": [0.01],
        "n_samples": [100],
        "shifts": [{"kind": "none"}],
        "seeds": 1,
        "set": [f'model="{mjcf}"'],
    }
    res = drcbf.batch(spec, jobs=1, out=tmp_path / "episodes.jsonl", report=False)
    assert res.outcome["ran"] == 2 and res.outcome["failed"] == 0, res.outcome
    cols = drcbf.read_results(res.results, dataframe=False)
    assert sorted(cols["job.filter"].tolist()) == ["cbf", "ho-dr-cbf"]
    assert (cols["metrics.collision_steps"] == 0).all()


def test_the_3d_quadrotor_flies_past_its_spheres_from_python():
    """A free-floating robot (models/quadrotor.xml, a free joint and four rotors):
    the state is (qpos with its quaternion, qvel), 7 + 6 entries; the DR filter
    reaches the goal with no collision and no step above 1 − α, the vanilla CBF has
    steps above it."""
    path, mjcf = _paths("quadrotor.toml", "quadrotor.xml")
    r = drcbf.run(path, compare=["cbf", "ho-dr-cbf"], set={"model": str(mjcf)})
    assert r.complete, r.summary
    cbf, dr = r["cbf"], r["ho-dr-cbf"]
    assert dr.summary["outcome"] == "goal", dr.summary
    assert dr.summary["collision_steps"] == 0
    assert dr.summary["steps_violating"] == 0
    assert cbf.summary["steps_violating"] > 0
    steps = dr.steps
    assert steps["state"].shape[1] == 13  # 7 qpos (position, quaternion) + 6 qvel
    # The guarded point (the site `centre`) in 3-D: it starts at (0, 0, 1.5).
    np.testing.assert_allclose(steps["guarded_point"][0], [0.0, 0.0, 1.5], atol=1e-9)


def test_stock_mjcf_files_run_unedited_from_python(tmp_path, monkeypatch):
    """Gymnasium's reacher and dm_control's point mass as their authors wrote them
    (tests/stock_mjcf/), run from another working folder."""
    monkeypatch.chdir(tmp_path)
    for name, blind in (("gymnasium-reacher.toml", False), ("dm-control-point-mass.toml", True)):
        path = ROOT / "tests" / "stock_mjcf" / name
        if blind:
            # dm_control's point mass disables contacts: Python warns, as the CLI does.
            with pytest.warns(RuntimeWarning, match="counted where mj_geomDistance"):
                r = drcbf.run(path, compare=["none", "ho-dr-cbf"])
            assert "disables contacts" in r["none"].summary["collisions_by_distance"]
        else:
            r = drcbf.run(path, compare=["none", "ho-dr-cbf"])
            assert "collisions_by_distance" not in r["none"].summary
        assert r["none"].summary["outcome"] == "collision", name
        dr = r["ho-dr-cbf"].summary
        assert dr["outcome"] == "goal" and dr["collision_steps"] == 0, (name, dr)


def test_walls_and_joint_limits_run_from_python():
    # Issue 36's shipped files: the corridor's half-plane walls (the unicycle reaches
    # its goal with no contact) and the pendulum's joint-limit rows (under its LQR
    # the pole stays within 0.15 rad filtered and not unfiltered; pushed past its
    # limit by a joint-space PD, the slider's two rows alone hold the cart to
    # |x| ≤ 0.6 m; unfiltered it passes 1 m).
    r = drcbf.run(ROOT / "scenarios" / "corridor.toml", compare=["none", "cbf", "dr-cbf"])
    assert r["none"].summary["outcome"] == "collision"
    for k in ("cbf", "dr-cbf"):
        assert r[k].summary["outcome"] == "goal", r[k].summary
        assert r[k].summary["collision_steps"] == 0
    slider = "[{kind='joint-limit', name='cart_right', joint='slider', max=0.6}, {kind='joint-limit', name='cart_left', joint='slider', min=-0.6}]"
    shipped = drcbf.run(ROOT / "scenarios" / "inverted-pendulum.toml", compare=["none", "ho-dr-cbf"])
    theta = {k: np.abs(shipped[k].steps["state"][:, 1]).max() for k in ("none", "ho-dr-cbf")}
    assert theta["none"] > 0.15 >= theta["ho-dr-cbf"], theta
    push = ["mjcf.nominal='joint-pd'", "mjcf.q_target=[1.5, 0.0]", "mjcf.kp=4.0", "mjcf.kd=4.0", "filter.gains=[[4.0, 4.0]]"]
    p = drcbf.run(
        ROOT / "scenarios" / "inverted-pendulum.toml",
        compare=["none", "ho-dr-cbf"],
        set=[*push, f"obstacles={slider}"],
    )
    x_none = np.abs(p["none"].steps["state"][:, 0]).max()
    x_dr = np.abs(p["ho-dr-cbf"].steps["state"][:, 0]).max()
    assert x_none > 1.0 and x_dr < 0.6, (x_none, x_dr)
