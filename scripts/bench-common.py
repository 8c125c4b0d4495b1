"""Shared helpers of the bench-* scripts (not a command)."""
import os
import pathlib
import platform
import shutil
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parent.parent
BIN = ROOT / "target" / "release" / "drcbf"


def build():
    subprocess.run([str(ROOT / "scripts" / "fetch-mujoco")], check=True)
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, check=True)


def machine():
    model = platform.processor() or "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {model}"


def run_batch(toml, out, jobs=None, fresh=True, extra=()):
    """Runs `drcbf batch`; returns (wall seconds, child CPU seconds)."""
    out = pathlib.Path(out)
    if fresh and out.exists():
        out.unlink()
    args = [str(BIN), "batch", str(toml), "--out", str(out)] + list(extra)
    if jobs:
        args += ["--jobs", str(jobs)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(args, cwd=ROOT)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"batch {toml} failed")
    return wall, usage.ru_utime + usage.ru_stime


def report_table(report_md):
    """The markdown table of a report.md."""
    lines = pathlib.Path(report_md).read_text().splitlines()
    return "\n".join(l for l in lines if l.startswith("|"))


def copy_figure(src, name):
    dst = ROOT / "docs" / "figures" / name
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)
    return f"docs/figures/{name}"


def update_readme(block, text):
    tmp = ROOT / "target" / f"readme-{block}.md"
    tmp.parent.mkdir(parents=True, exist_ok=True)
    tmp.write_text(text)
    subprocess.run([str(ROOT / "scripts" / "update-readme"), block, str(tmp)], check=True)
