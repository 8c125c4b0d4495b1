"""Every script in python/examples runs to exit 0 (each checks its own claim and
exits non-zero when it fails), with warnings as errors, from a scratch folder
(so it imports the installed package and writes nothing into the checkout)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from _support import PY_DIR, REPO

EXAMPLES = sorted((PY_DIR / "examples").glob("*.py"))


def run_example(path, cwd):
    return subprocess.run(
        [sys.executable, "-W", "error", str(path)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_there_are_examples():
    assert {p.name for p in EXAMPLES} >= {
        "wall_double_integrator.py",
        "risk_of_your_samples.py",
        "filter_your_policy.py",
        "episodes_as_arrays.py",
        "point_robot_h_only.py",
        "learn_through_filter.py",
    }


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_example_runs(path, tmp_path):
    out = run_example(path, tmp_path)
    assert out.returncode == 0, f"exit {out.returncode}\nstdout:\n{out.stdout}\nstderr:\n{out.stderr}"
    assert out.stdout.strip(), "an example says what it found"
    assert list(tmp_path.iterdir()) == []


def test_wall_example_prints_the_rust_examples_line(tmp_path):
    rust = REPO / "target" / "debug" / "examples" / "wall_double_integrator"
    if not rust.is_file():
        pytest.skip("the Rust example is not built (target/debug/examples/wall_double_integrator)")
    want = subprocess.run([str(rust)], capture_output=True, text=True, timeout=60)
    assert want.returncode == 0, want.stderr
    got = run_example(PY_DIR / "examples" / "wall_double_integrator.py", tmp_path)
    assert got.returncode == 0, got.stderr
    assert got.stdout == want.stdout
