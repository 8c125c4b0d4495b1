"""drcbf.run against `drcbf run`: the summary document field by field and bit
for bit, the per-step arrays against `--steps`, recordings, and overrides."""

from __future__ import annotations

import json

import numpy as np
import pytest

import drcbf
from _support import TIMING_FIELDS, diff_docs, run_cli, without_timings

CASES = [
    # (scenario, compare, seed)
    ("dubins", ["cbf", "dr-cbf"], None),
    ("quadcopter", ["cbf", "ho-dr-cbf"], 3),
    ("diffdrive", [], None),
]


@pytest.mark.parametrize("scenario,compare,seed", CASES, ids=[c[0] for c in CASES])
def test_summary_equals_cli_summary(tmp_path, scenario, compare, seed):
    args = ["run", scenario, "--summary", tmp_path / "s.json"]
    if compare:
        args += ["--compare", ",".join(compare)]
    if seed is not None:
        args += ["--seed", seed]
    out = run_cli(args, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    cli = json.loads((tmp_path / "s.json").read_text())
    r = drcbf.run(scenario, compare=compare, seed=seed)
    # Only the wall-clock fields differ between two runs: the step latency
    # percentiles latency_p50_us and latency_p99_us (TIMING_FIELDS). They exist
    # in both documents, for every controller.
    for doc in (cli, r.summary):
        for c in doc["controllers"]:
            assert TIMING_FIELDS <= set(c)
            assert all(c[k] > 0 for k in TIMING_FIELDS)
    assert diff_docs(without_timings(r.summary), without_timings(cli)) == []
    assert r.summary.keys() == cli.keys()
    assert r.complete and cli["complete"] is True
    assert r.summary["scenario"] == scenario
    assert r.summary["seed"] == (1 if seed is None else seed)
    want = compare or [drcbf.scenario(scenario)["filter"]["kind"]]
    assert [e.controller for e in r] == want
    for e in r:
        assert e.summary is r.summary["controllers"][[c.controller for c in r].index(e.controller)]


def test_per_step_arrays_equal_cli_steps_log(tmp_path):
    out = run_cli(["run", "dubins", "--compare", "dr-cbf", "--steps", tmp_path / "st.jsonl"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    lines = [json.loads(l) for l in (tmp_path / "st.jsonl").read_text().splitlines()]
    s = drcbf.run("dubins", compare=["dr-cbf"])["dr-cbf"].steps
    assert len(lines) == len(s["time"])
    assert [l["step"] for l in lines] == list(range(len(lines)))
    np.testing.assert_array_equal(s["time"], [l["time_secs"] for l in lines])
    np.testing.assert_array_equal(s["state"], [l["state"] for l in lines])
    np.testing.assert_array_equal(s["u"], [l["u"] for l in lines])
    ob = [l["obstacles"] for l in lines]
    for key, field in [("risk", "risk"), ("h", "h"), ("p_true", "p_true"), ("clearance", "clearance_m")]:
        np.testing.assert_array_equal(s[key], [[o[field] for o in row] for row in ob], err_msg=key)
    np.testing.assert_array_equal(s["w1_to_samples"], [[o["premise"]["w1_to_samples"] for o in row] for row in ob])
    np.testing.assert_array_equal(s["premise"], [[o["premise"]["holds"] for o in row] for row in ob])
    np.testing.assert_array_equal(s["theorem_violated"], [[o["premise"]["theorem_violated"] for o in row] for row in ob])


@pytest.fixture(scope="module")
def dubins_run():
    return drcbf.run("dubins", compare=["none", "cbf", "dr-cbf"])


def test_steps_arrays(dubins_run):
    r = dubins_run
    assert len(r) == 3 and [e.controller for e in r] == ["none", "cbf", "dr-cbf"]
    for e in r:
        s, m = e.steps, e.summary
        t = len(s["time"])
        assert t == m["steps"] > 0
        assert s["time"][0] == 0.0 and (np.diff(s["time"]) > 0).all()
        np.testing.assert_allclose(np.diff(s["time"]), 0.01, atol=1e-9)
        assert s["state"].shape == (t, 3)
        assert s["u"].shape == s["u_nom"].shape == (t, 3)
        assert s["status"].shape == (t,)
        for k in ("risk", "h", "p_true", "clearance", "slack", "w1_to_samples"):
            assert s[k].shape == (t, 1) and s[k].dtype == np.float64, k
        for k in ("premise", "theorem_violated"):
            assert s[k].shape == (t, 1) and s[k].dtype == bool, k
        # the summary is made of these steps
        assert m["min_clearance_m"] == s["clearance"].min()
        assert m["max_p_violation"] == s["p_true"].max()
        assert m["max_risk"] == s["risk"].max()
        assert m["steps_violating"] == int((s["p_true"] > 1 - m["alpha"]).any(axis=1).sum())
        assert m["risk_positive_steps"] == int((s["risk"] > 0).any(axis=1).sum())
        assert m["mean_w1_to_samples"] == pytest.approx(s["w1_to_samples"].mean(), rel=1e-12)
        assert m["premise_held"] == int(s["premise"].sum())
        assert m["theorem_violations"] == int(s["theorem_violated"].sum())
    assert (r["none"].steps["status"] == -1).all()  # unfiltered
    assert (r["dr-cbf"].steps["status"] == 0).all()  # optimal throughout
    # the DR filter keeps further from the obstacle than the vanilla CBF
    assert r["dr-cbf"].summary["min_clearance_m"] > r["cbf"].summary["min_clearance_m"] > 0
    assert r["none"].summary["outcome"] == "collision"


def test_run_result_api(dubins_run):
    r = dubins_run
    assert r[0] is r.episodes[0] and r["cbf"] is r.episodes[1]
    with pytest.raises(KeyError, match="cvar-cbc"):
        r["cvar-cbc"]
    assert repr(r) == "RunResult(scenario='dubins', seed=1, controllers=['none', 'cbf', 'dr-cbf'], complete=True)"
    assert r.complete is True


def test_steps_false_gives_no_arrays():
    r = drcbf.run("dubins", compare=["cbf"], steps=False)
    assert r["cbf"].summary["steps"] > 0
    assert all(v.size == 0 for v in r["cbf"].steps.values())


def test_seed_changes_the_episode():
    a = drcbf.run("dubins", compare=["dr-cbf"], steps=False)
    b = drcbf.run("dubins", compare=["dr-cbf"], seed=2, steps=False)
    assert a.summary["seed"] == 1 and b.summary["seed"] == 2
    assert a["dr-cbf"].summary["min_clearance_m"] != b["dr-cbf"].summary["min_clearance_m"]


def test_save_writes_a_recording(tmp_path):
    path = tmp_path / "x.rrd"
    r = drcbf.run("dubins", compare=["dr-cbf"], save=path, steps=False)
    assert r.complete
    data = path.read_bytes()
    assert len(data) > 10_000
    # the CLI's recording of the same run opens with the same magic bytes
    cli_path = tmp_path / "cli.rrd"
    out = run_cli(["run", "dubins", "--compare", "dr-cbf", "--save", cli_path], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    cli = cli_path.read_bytes()
    assert cli[:4] == b"RRF2"
    assert data[:4] == b"RRF2"
    # no temporaries left beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cli.rrd", "x.rrd"]


def test_set_changes_the_result(tmp_path):
    default = drcbf.run("dubins", compare=["cbf", "dr-cbf"])
    a09 = drcbf.run("dubins", compare=["cbf", "dr-cbf"], set={"filter.alpha": 0.9})
    listed = drcbf.run("dubins", compare=["cbf", "dr-cbf"], set=["filter.alpha=0.9"])
    assert [c["alpha"] for c in default.summary["controllers"]] == [0.95, 0.95]
    assert [c["alpha"] for c in a09.summary["controllers"]] == [0.9, 0.9]
    assert without_timings(a09.summary) == without_timings(listed.summary)
    # The dubins measure is the sample maximum, so α does not move the robot; it
    # moves the violation threshold P_true > 1 − α: the vanilla CBF's steps above
    # 0.10 are fewer than those above 0.05.
    np.testing.assert_array_equal(a09["cbf"].steps["state"], default["cbf"].steps["state"])
    p = default["cbf"].steps["p_true"]
    assert default["cbf"].summary["steps_violating"] == int((p > 1 - 0.95).any(axis=1).sum()) == 76
    assert a09["cbf"].summary["steps_violating"] == int((p > 1 - 0.9).any(axis=1).sum())
    assert a09["cbf"].summary["steps_violating"] < default["cbf"].summary["steps_violating"]
    out = run_cli(
        ["run", "dubins", "--compare", "cbf,dr-cbf", "--set", "filter.alpha=0.9", "--summary", tmp_path / "s.json"]
    )
    assert out.returncode == 0, out.stderr
    cli = json.loads((tmp_path / "s.json").read_text())
    assert diff_docs(without_timings(a09.summary), without_timings(cli)) == []


def test_set_changes_the_trajectory():
    a = drcbf.run("dubins", compare=["dr-cbf"], set={"filter.measure": "wasserstein-ball", "filter.epsilon": 0.02})
    b = drcbf.run("dubins", compare=["dr-cbf"])
    assert not np.array_equal(a["dr-cbf"].steps["state"], b["dr-cbf"].steps["state"])
    assert a["dr-cbf"].summary["min_clearance_m"] != b["dr-cbf"].summary["min_clearance_m"]


def test_scenario_as_dict_and_file(tmp_path):
    spec = drcbf.scenario("dubins")
    spec["filter"]["alpha"] = 0.9
    from_dict = drcbf.run(spec, compare=["dr-cbf"], steps=False)
    ref = drcbf.run("dubins", compare=["dr-cbf"], set={"filter.alpha": 0.9}, steps=False)
    assert without_timings(from_dict.summary)["controllers"] == without_timings(ref.summary)["controllers"]
    toml_path = tmp_path / "mine.toml"
    out = run_cli(["scenarios", "dubins"])
    assert out.returncode == 0
    toml_path.write_text(out.stdout)
    from_file = drcbf.run(toml_path, compare=["dr-cbf"], steps=False)
    default = drcbf.run("dubins", compare=["dr-cbf"], steps=False)
    assert without_timings(from_file.summary)["controllers"] == without_timings(default.summary)["controllers"]


def test_a_recording_reads_back_as_arrays(tmp_path):
    # Was missing: a .rrd could not be read back from Python.
    path = tmp_path / "d.rrd"
    r = drcbf.run("dubins", compare=["cbf", "dr-cbf"], save=path, set={"duration_secs": 1.0}, steps=True)
    rec = drcbf.read_recording(path)
    t, h = rec["series"]["plots/dr-cbf/h/obstacle_0"]
    assert t.dtype == np.float64 and len(t) == len(h) == 100
    assert np.all(np.diff(t) > 0)
    # The recorded h(x, 0) is the episode's own, step for step.
    steps = r["dr-cbf"].steps
    np.testing.assert_allclose(h, steps["h"][:, 0], rtol=0, atol=0)
    np.testing.assert_allclose(t, steps["time"], rtol=0, atol=1e-9)
    assert "events/dr-cbf" in rec["events"]
    assert "dubins" in rec["legend"]
    assert "plane of motion" in rec["views"]


def test_a_world_that_answers_the_samples_attains_r():
    # world.adversary as a nested mapping: at r = ε the sample-worst law's CVaR is R
    # on every held step (slack 0), and the chance-worst one comes close to 1 − α.
    ball = {"filter.measure": "wasserstein-ball", "filter.epsilon": 0.05}
    r = drcbf.run("dubins", compare=["dr-cbf"], set={**ball, "world.adversary": {"kind": "sample-worst", "radius": 0.05}})
    m = r["dr-cbf"].summary
    assert m["premise_held"] > 700 and m["cvar_checked_steps"] == m["premise_held"]
    assert m["cvar_check_violations"] == 0
    assert abs(m["min_cvar_slack"]) < 1e-9 and abs(m["mean_cvar_slack"]) < 1e-9
    assert np.allclose(r["dr-cbf"].steps["w1_to_samples"], 0.05, atol=1e-12)
    c = drcbf.run("dubins", compare=["dr-cbf"], set={**ball, "world.adversary": {"kind": "sample-chance-worst", "radius": 0.05}})
    assert 0.04 < c["dr-cbf"].summary["max_p_premise_held"] <= 0.05
    with pytest.raises(ValueError, match="world.adversary.radius"):
        drcbf.run("dubins", set={"world.adversary": {"kind": "sample-worst", "radius": -1.0}})


def test_reading_a_missing_recording_is_file_not_found(tmp_path):
    # It was a RuntimeError; the documented type of a missing file is FileNotFoundError.
    with pytest.raises(FileNotFoundError, match="nothing.rrd"):
        drcbf.read_recording(tmp_path / "nothing.rrd")
