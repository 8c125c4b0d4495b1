"""Ctrl-C during long calls: the call stops soon with KeyboardInterrupt, and a
batch keeps the records it wrote (running it again resumes from them)."""

import json
import signal
import subprocess
import sys
import textwrap
import time

import pytest

BATCH = {
    "name": "interrupt",
    "scenarios": ["dubins"],
    "filters": ["cbf", "dr-cbf"],
    "measures": ["worst"],
    "epsilons": [0.01],
    "n_samples": [100],
    "shifts": [{"kind": "none"}],
    "seeds": 400,
}

SCRIPT = textwrap.dedent(
    """
    import json, sys, drcbf
    spec, out = json.loads(sys.argv[1]), sys.argv[2]
    print("started", flush=True)
    try:
        drcbf.batch(spec, jobs=1, out=out, report=False)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
        sys.exit(3)
    print("finished", flush=True)
    """
)


def test_ctrl_c_stops_a_batch_and_keeps_its_records(tmp_path):
    out = tmp_path / "episodes.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-c", SCRIPT, json.dumps(BATCH), str(out)],
        stdout=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    assert proc.stdout.readline().strip() == "started"
    # Wait until some episodes are on disk, then interrupt.
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not out.exists() or out.stat().st_size == 0):
        time.sleep(0.05)
    assert out.exists() and out.stat().st_size > 0, "no record written within 60 s"
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=60)
    stopped_in = time.monotonic() - t0
    assert proc.returncode == 3, f"exit {proc.returncode}, printed {rest!r}"
    assert "interrupted" in rest
    # Stopped between episodes, long before the 800 jobs were done.
    lines = [l for l in out.read_text().splitlines() if l.strip()]
    assert 0 < len(lines) < 800
    for l in lines:
        json.loads(l)  # every record whole
    assert stopped_in < 30

    import drcbf

    # Resuming the same batch skips the episodes already recorded.
    spec = dict(BATCH, seeds=1)
    res = drcbf.batch(spec, jobs=1, out=out, report=False)
    # The first job (cbf, seed 0) ran first with one worker: it is held and skipped;
    # every other record is outside the one-seed grid (foreign), none is lost.
    o = res.outcome
    assert o["skipped"] >= 1, o
    assert o["ran"] + o["skipped"] == 2, o
    assert o["foreign"] == len(lines) - o["skipped"], o
    assert o["cancelled"] is False


@pytest.mark.parametrize("seconds", [1.0])
def test_ctrl_c_stops_time_steps(seconds, tmp_path):
    script = textwrap.dedent(
        """
        import sys, drcbf
        f = drcbf.SafetyFilter.from_scenario("dubins", set={"qp.objective": "min-norm"})
        print("started", flush=True)
        try:
            f.time_steps([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], n=10**9)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            sys.exit(3)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, cwd=tmp_path)
    assert proc.stdout.readline().strip() == "started"
    time.sleep(seconds)
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=60)
    assert proc.returncode == 3, rest


def test_ctrl_c_stops_a_run_between_steps(tmp_path):
    script = textwrap.dedent(
        """
        import sys, drcbf
        print("started", flush=True)
        try:
            # About 500 000 control steps: far longer than the test waits.
            drcbf.run("dubins", compare=["cbf"], set={
                "duration_secs": 5000.0,
                "goal.state": [1e5, 1e5, 0.0],
                "obstacles": [{"kind": "circle", "name": "obstacle_0", "centre": [-50.0, -50.0], "radius": 0.4}],
            })
        except KeyboardInterrupt:
            print("interrupted", flush=True)
            sys.exit(3)
        print("finished", flush=True)
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, cwd=tmp_path)
    assert proc.stdout.readline().strip() == "started"
    time.sleep(1.5)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=60)
    assert proc.returncode == 3, rest
    assert time.monotonic() - t0 < 10
