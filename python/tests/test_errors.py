"""Every error path: the exception class, and the message — the command line's
one line (minus its ``error: `` prefix) wherever the CLI meets the same input."""

from __future__ import annotations

import re

import numpy as np
import pytest

import drcbf
from _support import run_cli, write_samples

S = [0.1, -0.2, 0.3, 0.05]


def cli_risk_error(tmp_path, *args, samples=S):
    f = write_samples(tmp_path / "w.txt", samples)
    out = run_cli(["risk", *args, "--samples", f])
    assert out.returncode == 2, out.stdout
    return out.error_line


def raised(fn):
    with pytest.raises(Exception) as e:
        fn()
    return e.value


# --- risk ---------------------------------------------------------------------------


def test_unknown_measure(tmp_path):
    with pytest.raises(ValueError, match="^unknown measure `cvarr` \\(one of (.*)\\)$") as e:
        drcbf.risk(S, measure="cvarr")
    names = re.search(r"one of (.*)\)$", str(e.value)).group(1).split(", ")
    # the CLI (clap) refuses it with the same list of names
    line = cli_risk_error(tmp_path, "--measure", "cvarr")
    assert "'cvarr'" in line
    assert re.search(r"\[possible values: (.*?)\]", line).group(1).split(", ") == names == list(drcbf.MEASURES)


RISK_PARAM_CASES = [
    # (python kwargs, cli args)
    (dict(measure="cvar", alpha=1.5), ["--measure", "cvar", "--alpha=1.5"]),
    (dict(measure="cvar", alpha=0.0), ["--measure", "cvar", "--alpha=0"]),
    (dict(measure="wasserstein-ball", epsilon=-1.0), ["--measure", "wasserstein-ball", "--epsilon=-1"]),
    (dict(measure="wasserstein-penalty", support=(-1, 1), lam=-1.0), ["--measure", "wasserstein-penalty", "--support=-1,1", "--lambda=-1"]),
    (dict(measure="wasserstein-ball", support=(0.15, 0.5)), ["--measure", "wasserstein-ball", "--support=0.15,0.5"]),
]
IDS = ["alpha=1.5", "alpha=0", "epsilon<0", "lambda<0", "sample-outside-support"]


@pytest.mark.parametrize("kw,args", RISK_PARAM_CASES, ids=IDS)
def test_risk_parameter_message_equals_cli(tmp_path, kw, args):
    e = raised(lambda: drcbf.risk(S, **kw))
    assert str(e) == cli_risk_error(tmp_path, *args)


@pytest.mark.parametrize("kw,args", RISK_PARAM_CASES, ids=IDS)
def test_risk_parameter_is_value_error(kw, args):
    # Was a bug: these bad values raise RuntimeError, not ValueError: errors.rs::to_py
    # maps ParamError/ScenarioError/... to ValueError but not the risk layer's
    # RiskError (InvalidParameter, support inverted, sample outside the support,
    # negative weights), which falls through to RuntimeError ("a solver gave up").
    with pytest.raises(ValueError):
        drcbf.risk(S, **kw)


def test_risk_weights_errors():
    with pytest.raises(ValueError, match=r"^weights has 1 entries, samples 4 per set$"):
        drcbf.risk(S, weights=[1.0])
    # Was a bug (as test_risk_parameter_is_value_error): RuntimeError
    with pytest.raises(ValueError, match="must sum to 1"):
        drcbf.risk(S, weights=[0.5, 0.5, 0.5, 0.5])


def test_missing_support(tmp_path):
    with pytest.raises(ValueError) as e:
        drcbf.risk(S, measure="wasserstein-penalty")
    assert str(e.value) == "measure wasserstein-penalty needs a support [lo, hi]"
    assert str(e.value) == cli_risk_error(tmp_path, "--measure", "wasserstein-penalty")


def test_unknown_path():
    with pytest.raises(ValueError, match=r"^unknown path `foo` \(closed-form or program\)$"):
        drcbf.risk(S, path="foo")


def test_nan_in_samples_names_the_entry(tmp_path):
    with pytest.raises(ValueError, match=r"^samples\[2\] = NaN is not finite$"):
        drcbf.risk([0.1, 0.2, float("nan"), 0.3])
    with pytest.raises(ValueError, match=r"^samples\[1\] = inf is not finite$"):
        drcbf.risk(np.array([0.1, np.inf]))
    with pytest.raises(ValueError, match=r"^weights\[0\] = NaN is not finite$"):
        drcbf.risk(S, weights=[np.nan, 0.5, 0.25, 0.25])
    with pytest.raises(ValueError, match=r"^h = NaN must be finite$"):
        drcbf.risk(S, h=float("nan"))
    # The CLI reads the same data from a file and words it as the core does
    # ("non-finite `values` at index 2: NaN"): both name the index, the Python
    # message names the argument.
    line = cli_risk_error(tmp_path, "--measure", "cvar", samples=[0.1, 0.2, float("nan"), 0.3])
    assert line == "non-finite `values` at index 2: NaN"


def test_nan_in_a_batch_names_row_and_column():
    # Was a bug: in a 2-D batch the message gives the flat index: the NaN at row 1,
    # column 1 of a 2×2 array is reported as "samples[3] = NaN is not finite",
    # an index the array does not have. It should name samples[1, 1].
    m = np.array([[0.1, 0.2], [0.3, np.nan]])
    with pytest.raises(ValueError, match=r"samples\[1, ?1\]|samples\[1\]\[1\]"):
        drcbf.risk(m)


def test_dimensions_and_dtypes():
    with pytest.raises(ValueError, match=r"^samples must be 1-D or 2-D, got shape \(2, 2, 2\)$"):
        drcbf.risk(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match=r"^samples must be 1-D or 2-D, got shape \(\)$"):
        drcbf.risk(0.5)
    with pytest.raises(TypeError, match="^samples must be an array of real numbers, got dtype complex128$"):
        drcbf.risk(np.zeros(3, dtype=complex))
    with pytest.raises(TypeError, match="got dtype <U"):
        drcbf.risk(["a", "b"])
    with pytest.raises(TypeError, match="got dtype object"):
        drcbf.risk(np.array([1.0, None], dtype=object))
    with pytest.raises(ValueError, match=r"^samples: no samples \(N = 0\)$"):
        drcbf.risk([])
    with pytest.raises(ValueError, match=r"^support must be \(lo, hi\), got \(1,\)$"):
        drcbf.risk(S, measure="wasserstein-ball", support=(1,))


def test_non_contiguous_arrays_are_read_as_their_values():
    rng = np.random.default_rng(3)
    v = rng.normal(size=41)
    for view in (v[::2], v[::-1], v[3:30:3]):
        assert not view.flags.c_contiguous or view.strides[0] < 0
        a = drcbf.risk(view, measure="cvar", alpha=0.8)
        b = drcbf.risk(np.ascontiguousarray(view), measure="cvar", alpha=0.8)
        assert a.value == b.value
        np.testing.assert_array_equal(a.weights, b.weights)
    m = rng.normal(size=(4, 20))
    view = m[:, ::2]
    assert not view.flags.c_contiguous and not view.flags.f_contiguous
    np.testing.assert_array_equal(
        drcbf.risk(view, measure="cvar", alpha=0.8).value,
        drcbf.risk(np.ascontiguousarray(view), measure="cvar", alpha=0.8).value,
    )


# --- filter -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dubins():
    return drcbf.SafetyFilter.from_scenario("dubins")


def test_wrong_state_length(dubins):
    with pytest.raises(ValueError, match="^x has 2 entries, needs 3$"):
        dubins.step([0.0, 0.0])
    with pytest.raises(ValueError, match="^u_nom has 2 entries, needs 3$"):
        dubins.step([0.0, 0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="^x has 4 entries, needs 3$"):
        dubins.risk_at([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="^x has 2 entries, needs 3$"):
        dubins.time_steps([0.0, 0.0], None, 3)


def test_bad_state_values(dubins):
    with pytest.raises(ValueError, match=r"^x\[2\] = NaN is not finite$"):
        dubins.step([0.0, 0.0, np.nan])
    with pytest.raises(ValueError, match=r"^t\[0\] = NaN is not finite$"):
        dubins.step([0.0, 0.0, 0.0], t=float("nan"))
    # A wrong shape is a ValueError (as for risk's samples); a wrong type a TypeError.
    with pytest.raises(ValueError, match="^x must be a 1-D array, got 2 dimensions$"):
        dubins.step(np.zeros((3, 1)))
    with pytest.raises(TypeError, match="^x must be a 1-D array of numbers, got str$"):
        dubins.step("abc")
    with pytest.raises(ValueError, match=r"^obstacle = 3: only 1 obstacles$"):
        dubins.samples(3)


def test_unknown_scenario(dubins):
    with pytest.raises(ValueError) as e:
        drcbf.SafetyFilter.from_scenario("dubbins")
    out = run_cli(["run", "dubbins"])
    assert out.returncode == 2
    assert str(e.value) == out.error_line
    assert str(e.value).startswith("unknown scenario `dubbins` (built-ins: dubins, quadcopter")
    with pytest.raises(ValueError) as e2:
        drcbf.run("dubbins")
    assert str(e2.value) == out.error_line
    with pytest.raises(ValueError, match="^unknown scenario `nope`"):
        drcbf.scenario("nope")
    with pytest.raises(ValueError, match="^unknown filter kind `foo`"):
        drcbf.SafetyFilter.from_scenario("dubins", kind="foo")


def test_missing_scenario_file(tmp_path):
    path = tmp_path / "nope.toml"
    out = run_cli(["run", "--config", path])
    assert out.returncode == 2
    for call in (lambda: drcbf.run(path), lambda: drcbf.run(str(path)), lambda: drcbf.SafetyFilter.from_scenario(path)):
        with pytest.raises(FileNotFoundError) as e:
            call()
        assert str(e.value) == out.error_line
        assert "No such file or directory" in str(e.value)


@pytest.mark.parametrize(
    "key,value",
    [("filter.alphaa", 0.9), ("filter.alpha", 1.9), ("goal.tolerance_m", -1.0), ("nonsense", 1)],
)
def test_bad_set_message_equals_cli(key, value):
    out = run_cli(["run", "dubins", "--set", f"{key}={value}"])
    assert out.returncode == 2
    for call in (
        lambda: drcbf.run("dubins", set={key: value}),
        lambda: drcbf.run("dubins", set=[f"{key}={value}"]),
        lambda: drcbf.SafetyFilter.from_scenario("dubins", set={key: value}),
    ):
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == out.error_line


def test_bad_set_arguments():
    with pytest.raises(ValueError, match=r'^set\["filter.alpha"\] = None: TOML has no null$'):
        drcbf.run("dubins", set={"filter.alpha": None})
    with pytest.raises(TypeError, match="^expected a scenario name, a path or a dict, got int$"):
        drcbf.run(5)


def test_unknown_controller_message_equals_cli():
    out = run_cli(["run", "dubins", "--compare", "cbff"])
    assert out.returncode == 2
    e = raised(lambda: drcbf.run("dubins", compare=["cbff"]))
    assert str(e) == out.error_line


def test_unknown_controller_is_value_error():
    # Was a bug: an unknown name in `compare` raises RuntimeError("unknown controller
    # `cbff` in --compare (one of ...)"); it is a bad value, so ValueError (the
    # same name given as kind= to from_scenario is one).
    with pytest.raises(ValueError):
        drcbf.run("dubins", compare=["cbff"])


def test_save_to_a_directory(tmp_path):
    out = run_cli(["run", "dubins", "--compare", "cbf", "--save", tmp_path])
    assert out.returncode == 2
    e = raised(lambda: drcbf.run("dubins", compare=["cbf"], save=tmp_path))
    assert str(e) == out.error_line
    # Was a bug: a refused output file raises RuntimeError; the docs promise OSError
    # (and its subclasses) for files — IsADirectoryError here.
    assert isinstance(e, OSError), type(e)


def test_save_into_a_new_folder(tmp_path):
    # Was a bug: `drcbf run --save DIR/sub/x.rrd` creates the missing folders and writes
    # the recording (exit 0); drcbf.run(save=...) refuses the same path with
    # RuntimeError("cannot write recording to …: its folder does not exist").
    out = run_cli(["run", "dubins", "--compare", "cbf", "--save", tmp_path / "cli" / "sub" / "x.rrd"])
    assert out.returncode == 0 and (tmp_path / "cli" / "sub" / "x.rrd").stat().st_size > 0
    target = tmp_path / "py" / "sub" / "x.rrd"
    drcbf.run("dubins", compare=["cbf"], save=target, steps=False)
    assert target.stat().st_size > 0


# --- batches ------------------------------------------------------------------------


def test_missing_batch_file(tmp_path):
    path = tmp_path / "nope.toml"
    out = run_cli(["batch", path])
    assert out.returncode == 2
    with pytest.raises(FileNotFoundError) as e:
        drcbf.batch(path, out=tmp_path / "x.jsonl")
    assert str(e.value) == out.error_line


@pytest.mark.parametrize(
    "text,pattern",
    [
        ('name = "x"\nscenarios = ["dubins"]\nfilters = ["cbf", "cbf"]\nseeds = 1\n', "lists `cbf` twice"),
        ('name = "x"\nscenarios = ["dubins"]\nfilterz = ["cbf"]\nseeds = 1\n', "unknown field `filterz`"),
        ('name = "../x"\nscenarios = ["dubins"]\nfilters = ["cbf"]\nseeds = 1\n', "must be one plain file name"),
    ],
    ids=["repeated", "unknown-key", "bad-name"],
)
def test_bad_batch_file_message_equals_cli(tmp_path, text, pattern):
    spec = tmp_path / "b.toml"
    spec.write_text(text)
    out = run_cli(["batch", spec, "--out", tmp_path / "x.jsonl"])
    assert out.returncode == 2
    with pytest.raises(ValueError, match=pattern) as e:
        drcbf.batch(spec, out=tmp_path / "x.jsonl")
    assert str(e.value) == out.error_line
    assert not (tmp_path / "x.jsonl").exists()


def test_bad_batch_arguments(tmp_path):
    spec = {"name": "x", "scenarios": ["dubins"], "filters": ["cbf"], "seeds": 1}
    with pytest.raises(ValueError, match="^jobs must be ≥ 1$"):
        drcbf.batch(spec, jobs=0, out=tmp_path / "x.jsonl")
    with pytest.raises(ValueError, match="^<dict>: `filters` lists `cbf` twice"):
        drcbf.batch({**spec, "filters": ["cbf", "cbf"]}, out=tmp_path / "x.jsonl")
    toml = tmp_path / "x.toml"
    toml.write_text('name = "x"\nscenarios = ["dubins"]\nfilters = ["cbf"]\nseeds = 1\n')
    out = run_cli(["batch", toml, "--shard", "3/2", "--out", tmp_path / "y.jsonl"])
    assert out.returncode == 2
    e = raised(lambda: drcbf.batch(toml, shard=(3, 2), out=tmp_path / "y.jsonl"))
    assert str(e) == out.error_line
    # Was a bug: a bad shard is a bad value, raised as RuntimeError
    assert isinstance(e, ValueError), type(e)


# --- noise --------------------------------------------------------------------------


def test_invalid_noise():
    with pytest.raises(ValueError, match=r"^invalid parameter `noise.std` = -1: must be finite and in \[1e-100, 1e100\]$"):
        drcbf.Noise.gaussian(0, -1)
    with pytest.raises(ValueError, match=r"^invalid parameter `noise.std` = NaN"):
        drcbf.Noise.gaussian(0, float("nan"))
    with pytest.raises(ValueError, match=r"^invalid parameter `noise.hi` = 0: must exceed noise.lo$"):
        drcbf.Noise.uniform(1, 0)
    with pytest.raises(ValueError, match=r"^invalid parameter `noise.weight` = 1.5: must be in \[0, 1\]$"):
        drcbf.Noise.mixture(0, 1, 0, 1, 1.5)
    with pytest.raises(ValueError, match="^noise law: missing field `mean`"):
        drcbf.Noise.from_json('{"kind": "gaussian"}')
    with pytest.raises(ValueError, match="^noise law: "):
        drcbf.Noise.from_json("not json")
    with pytest.raises(ValueError, match=r"^t\[0\] = NaN is not finite$"):
        drcbf.Noise.gaussian(0, 1).cdf(np.array([np.nan]))


def test_w1_to_samples_outside_the_support():
    # Was a bug: w1_to_samples(law, samples, support) wants the samples inside the
    # support (its docstring); a sample outside it gives NaN silently instead of
    # a ValueError naming the sample (as drcbf.risk does: "noise sample 0 = 0.5
    # outside the support [0, 0.1]").
    law = drcbf.Noise.gaussian(0, 1)
    with pytest.raises(ValueError, match="outside the support"):
        drcbf.w1_to_samples(law, [0.5], support=(0.0, 0.1))


def test_calibrate_arguments():
    law = drcbf.Noise.gaussian(0, 1)
    with pytest.raises(ValueError, match="^needs n ≥ 1 and reps ≥ 1, got n = 0, reps = 1000$"):
        drcbf.calibrate(law, 0)
    with pytest.raises(ValueError, match="^confidence = 1.5: must be in"):
        drcbf.calibrate(law, 10, confidence=1.5)
    with pytest.raises(ValueError, match="^n × reps"):
        drcbf.calibrate(law, 10**6, reps=10**3)


def test_a_setting_that_used_to_panic_is_a_value_error():
    # `goal.state = []` on the diff-drive panicked inside the episode; validation
    # now refuses it with the command line's message (and a panic anywhere would
    # reach Python as a RuntimeError, never pyo3's PanicException).
    with pytest.raises(ValueError, match=r"goal\.state` = \[\]: needs at least the position"):
        drcbf.run("diffdrive", set={"goal.state": []})


def test_save_onto_the_scenario_file_is_refused(tmp_path):
    # Was a bug: drcbf.run("c.toml", save="c.toml") replaced the scenario with a
    # recording (the CLI refuses `--config c.toml --save c.toml`).
    scn = tmp_path / "c.toml"
    scn.write_text(drcbf._drcbf.scenario_toml("dubins"))
    before = scn.read_bytes()
    e = raised(lambda: drcbf.run(scn, compare=["cbf"], save=scn, set={"duration_secs": 0.3}))
    assert isinstance(e, OSError), type(e)
    assert "scenario" in str(e) and "save" in str(e), e
    assert scn.read_bytes() == before


def test_calibrate_samples_from_your_own_data(tmp_path):
    # Was missing: ε could be calibrated only against a scenario's (unknown) true law.
    rng = np.random.default_rng(3)
    data = rng.normal(0.0, 0.1, 2000)
    c = drcbf.calibrate_samples(data, n=100, confidence=0.95)
    assert c["m"] == 2000 and c["support_estimated"] is True
    (row,) = c["rows"]
    # The bootstrap estimate is near the need measured on the law itself (0.022 at N = 100).
    law = drcbf.calibrate(drcbf.Noise.gaussian(0.0, 0.1), 100, 0.95, reps=2000)
    assert abs(row["bootstrap"] - law["measured"]) < 0.15 * law["measured"], (row, law)
    assert row["dkw"] > row["bootstrap"]
    # The CLI gives the same numbers.
    path = tmp_path / "w.txt"
    path.write_text("\n".join(repr(float(v)) for v in data))
    out = run_cli(["calibrate", "--samples", path, "--n", "100", "--confidence", "0.95", "--format", "json"])
    assert out.returncode == 0, out.stderr
    import json

    assert json.loads(out.stdout)["rows"][0]["bootstrap"] == row["bootstrap"]
    with pytest.raises(ValueError, match="at least 2 samples"):
        drcbf.calibrate_samples([0.1], n=10)
    with pytest.raises(ValueError, match="outside the declared support"):
        drcbf.calibrate_samples(data, n=10, support=(-0.1, 0.1))


def test_risk_options_the_measure_does_not_read_are_checked(tmp_path):
    # Was a bug (CLI and Python): `measure="mean", alpha=1.5` passed because mean
    # reads no α; the CLI now refuses it, and Python the same way.
    with pytest.raises(ValueError, match=r"^alpha = 1\.5 must lie in \(0, 1\) \(checked although `mean` does not use it\)$"):
        drcbf.risk(S, measure="mean", alpha=1.5)
    with pytest.raises(ValueError, match="epsilon"):
        drcbf.risk(S, measure="cvar", epsilon=-1.0)
    line = cli_risk_error(tmp_path, "--measure", "mean", "--alpha=1.5")
    assert line == "--alpha = 1.5 must lie in (0, 1) (checked although `mean` does not use it)"


@pytest.mark.parametrize(
    "call",
    [
        lambda: drcbf.risk([0.1, 0.2, 0.3], measure="cvar", alpha="0.5"),
        lambda: drcbf.risk([0.1, 0.2, 0.3], measure="cvar", alpha=0.5 + 0j),
        lambda: drcbf.risk([0.1, 0.2, 0.3], measure="wasserstein-ball", epsilon=True),
        lambda: drcbf.dkw_radius("100"),
        lambda: drcbf.dkw_radius(100.0),
    ],
)
def test_numbers_given_as_strings_complex_or_booleans_are_type_errors(call):
    # float('0.5') took a string; a complex α lost its imaginary part.
    with pytest.raises(TypeError, match="must be a real number|must be an integer"):
        call()
