"""drcbf.batch and drcbf.read_results on a tiny grid (dubins, cbf and dr-cbf,
2 seeds): running, resuming, the report, the columns, and the records against
drcbf.run and against `drcbf batch` on the same grid."""

from __future__ import annotations

import json

import numpy as np
import pytest

import drcbf
from _support import run_cli

SPEC = {"name": "tiny", "scenarios": ["dubins"], "filters": ["cbf", "dr-cbf"], "seeds": 2}
SPEC_TOML = 'name = "tiny"\nscenarios = ["dubins"]\nfilters = ["cbf", "dr-cbf"]\nseeds = 2\n'


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("batch")
    first = drcbf.batch(SPEC, jobs=2, out=d / "episodes.jsonl")
    second = drcbf.batch(SPEC, jobs=2, out=d / "episodes.jsonl")
    return d, first, second


def test_batch_runs_and_resumes(tiny):
    d, first, second = tiny
    assert first.outcome["name"] == "tiny"
    assert (first.outcome["ran"], first.outcome["failed"], first.outcome["skipped"]) == (4, 0, 0)
    assert first.outcome["cancelled"] is False
    assert first.results == str(d / "episodes.jsonl")
    assert len((d / "episodes.jsonl").read_text().splitlines()) == 4
    # again: everything is already there
    assert (second.outcome["ran"], second.outcome["skipped"], second.outcome["stale"]) == (0, 4, 0)
    assert len((d / "episodes.jsonl").read_text().splitlines()) == 4


def test_report_is_written(tiny):
    d, first, _ = tiny
    assert first.report == str(d / "report")
    rep = d / "report"
    assert rep.is_dir()
    assert (rep / "report.md").stat().st_size > 0
    doc = json.loads((rep / "report.json").read_text())
    assert doc  # a table per cell


def test_no_report_and_shard(tmp_path):
    r = drcbf.batch({**SPEC, "seeds": 1}, jobs=1, out=tmp_path / "a.jsonl", report=False)
    assert r.report is None and not (tmp_path / "report").exists()
    assert r.outcome["ran"] == 2
    s = drcbf.batch({**SPEC, "seeds": 1}, jobs=1, shard=(2, 2), out=tmp_path / "b.jsonl")
    assert s.report is None and s.outcome["ran"] == 1
    a = drcbf.read_results(tmp_path / "a.jsonl", dataframe=False)
    b = drcbf.read_results(tmp_path / "b.jsonl", dataframe=False)
    # the jobs i with i mod 2 = 1: the second of the two
    assert list(b["key"]) == [a["key"][1]]


def test_read_results_columns(tiny):
    d, _, _ = tiny
    c = drcbf.read_results(d / "episodes.jsonl", dataframe=False)
    assert isinstance(c, dict)
    assert "job.filter" in c and "job.seed" in c and "key" in c
    metrics = [k for k in c if k.startswith("metrics.")]
    assert {"metrics.min_clearance_m", "metrics.outcome", "metrics.steps", "metrics.success"} <= set(metrics)
    assert all(len(v) == 4 for v in c.values())
    assert "trajectory" not in c and not any(k.startswith("scene") for k in c)
    assert sorted(c["job.filter"]) == ["cbf", "cbf", "dr-cbf", "dr-cbf"]
    assert c["job.filter"].dtype == object
    assert c["metrics.min_clearance_m"].dtype == np.float64
    assert c["metrics.success"].dtype == bool
    # seeds from 1 (base_seed defaults to drcbf run's seed)
    assert sorted(c["job.seed"].tolist()) == [1, 1, 2, 2]
    assert (c["metrics.outcome"] == "goal").all()
    assert {k.split(".")[0] for k in c} >= {"job", "metrics", "timing", "identity"}


def test_records_equal_run_summaries(tiny):
    d, _, _ = tiny
    c = drcbf.read_results(d / "episodes.jsonl", dataframe=False)
    for i in range(4):
        kind, seed = c["job.filter"][i], int(c["job.seed"][i])
        s = drcbf.run("dubins", compare=[kind], seed=seed, steps=False)[kind].summary
        for m in ("min_clearance_m", "max_p_violation", "mean_p_violation", "control_effort", "path_length_m"):
            assert c[f"metrics.{m}"][i] == s[m], (kind, seed, m)
        for m in ("steps", "risk_positive_steps", "premise_held", "theorem_violations"):
            assert c[f"metrics.{m}"][i] == s[m], (kind, seed, m)


def test_records_equal_cli_batch(tiny, tmp_path):
    d, _, _ = tiny
    spec = tmp_path / "tiny.toml"
    spec.write_text(SPEC_TOML)
    out = run_cli(["batch", spec, "--jobs", "2", "--no-report", "--out", tmp_path / "cli.jsonl"], cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    py = {json.loads(l)["key"]: json.loads(l) for l in (d / "episodes.jsonl").read_text().splitlines()}
    cli = {json.loads(l)["key"]: json.loads(l) for l in (tmp_path / "cli.jsonl").read_text().splitlines()}
    assert py.keys() == cli.keys()
    for k in py:
        assert py[k]["metrics"] == cli[k]["metrics"], k  # everything but `timing`
        assert py[k]["job"] == cli[k]["job"]
        assert py[k]["identity"] == cli[k]["identity"]
    # so a batch the CLI started resumes from Python (dict or file), and back
    again = drcbf.batch(SPEC, jobs=1, out=tmp_path / "cli.jsonl", report=False)
    assert (again.outcome["ran"], again.outcome["skipped"]) == (0, 4)
    again = drcbf.batch(spec, jobs=1, out=tmp_path / "cli.jsonl", report=False)
    assert (again.outcome["ran"], again.outcome["skipped"]) == (0, 4)


def test_trajectory_fingerprint_survives_read_results(tiny):
    # Was a bug: metrics.trajectory_fingerprint is a u64 hash (e.g. 17743255641833006005);
    # read_results turns every number into float64, which keeps 53 bits, so the
    # fingerprints read back are not the ones in the file (and two trajectories
    # whose hashes differ in the low bits compare equal).
    d, _, _ = tiny
    raw = [json.loads(l)["metrics"]["trajectory_fingerprint"] for l in (d / "episodes.jsonl").read_text().splitlines()]
    assert any(v > 2**53 for v in raw)
    c = drcbf.read_results(d / "episodes.jsonl", dataframe=False)
    assert [int(v) for v in c["metrics.trajectory_fingerprint"]] == raw


def test_all_missing_number_column_is_nan(tiny):
    # Was a bug: a numeric metric that is null in every record (metrics.tracking_rmse_m:
    # dubins has no reference to track) comes back as an object array of None,
    # while the docstring says "numbers become float arrays (a missing value is
    # NaN)" — and the same column is float64 as soon as one record has a value.
    d, _, _ = tiny
    c = drcbf.read_results(d / "episodes.jsonl", dataframe=False)
    col = c["metrics.tracking_rmse_m"]
    assert col.dtype == np.float64, (col.dtype, col)
    assert np.isnan(col).all()


def test_read_results_dataframe_needs_pandas(tiny):
    d, _, _ = tiny
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError):
            drcbf.read_results(d / "episodes.jsonl", dataframe=True)
        assert isinstance(drcbf.read_results(d / "episodes.jsonl"), dict)
    else:
        assert len(drcbf.read_results(d / "episodes.jsonl")) == 4


def test_read_results_of_a_missing_file(tmp_path):
    # Was a bug: read_results of a file that does not exist returns {} (an empty
    # table) instead of raising FileNotFoundError, as `drcbf report` does
    # ("error: nope.jsonl: No such file or directory (os error 2)").
    with pytest.raises(FileNotFoundError, match="No such file or directory"):
        drcbf.read_results(tmp_path / "nope.jsonl")


def test_read_results_gives_a_dataframe_when_pandas_is_installed(tmp_path, monkeypatch):
    # pandas is not a dependency (nor in the test venv): a stand-in module checks
    # that read_results hands it the columns when it is importable.
    import sys
    import types

    import drcbf

    spec = {
        "name": "df",
        "scenarios": ["dubins"],
        "filters": ["cbf"],
        "measures": ["worst"],
        "epsilons": [0.01],
        "n_samples": [100],
        "shifts": [{"kind": "none"}],
        "seeds": 1,
    }
    res = drcbf.batch(spec, jobs=1, out=tmp_path / "e.jsonl", report=False)
    fake = types.ModuleType("pandas")
    fake.DataFrame = lambda columns: ("DataFrame", columns)
    monkeypatch.setitem(sys.modules, "pandas", fake)
    kind, cols = drcbf.read_results(res.results)
    assert kind == "DataFrame" and cols["job.filter"].tolist() == ["cbf"]
    assert isinstance(drcbf.read_results(res.results, dataframe=False), dict)
