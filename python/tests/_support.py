"""Helpers shared by the tests: where the repository and the prebuilt ``drcbf``
binary are, how to run the binary and read its one-line errors, and how to
compare summary documents.

The tests compare the package with the command line wherever both exist, so
they need ``target/debug/drcbf`` (or ``$DRCBF_CLI``); those tests skip, saying
so, when it has not been built.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import List, Optional, Sequence

import pytest

PY_DIR = Path(__file__).resolve().parents[1]
REPO = PY_DIR.parent


def _cli_path() -> Optional[Path]:
    env = os.environ.get("DRCBF_CLI")
    if env:
        return Path(env)
    for profile in ("debug", "release"):
        p = REPO / "target" / profile / "drcbf"
        if p.is_file() and os.access(p, os.X_OK):
            return p
    return None


CLI = _cli_path()


class CliResult:
    def __init__(self, proc: subprocess.CompletedProcess):
        self.returncode = proc.returncode
        self.stdout = proc.stdout
        self.stderr = proc.stderr

    @property
    def error_line(self) -> str:
        """The last stderr line without its ``error: `` prefix."""
        lines = [l for l in self.stderr.splitlines() if l.strip()]
        assert lines, f"no stderr (exit {self.returncode}); stdout: {self.stdout!r}"
        line = lines[-1]
        assert line.startswith("error: "), line
        return line[len("error: ") :]

    def json(self):
        return json.loads(self.stdout)


def run_cli(args: Sequence[str], *, cwd: Optional[Path] = None, input: Optional[str] = None) -> CliResult:
    if CLI is None:
        pytest.skip("the drcbf binary is not built (target/debug/drcbf); set DRCBF_CLI")
    proc = subprocess.run(
        [str(CLI), *map(str, args)],
        cwd=cwd,
        input=input,
        capture_output=True,
        text=True,
        timeout=120,
    )
    return CliResult(proc)


def write_samples(path: Path, values) -> Path:
    """A samples file for ``drcbf risk``: one value a line, written with ``repr``
    (the shortest string that reads back as the same double)."""
    path.write_text("".join(f"{float(v)!r}\n" for v in values))
    return path


# Fields of `drcbf run --summary` (and of its `controllers` entries) that are
# wall-clock timings, different on every run: the filter's step latency
# percentiles in microseconds. Everything else is a deterministic result.
TIMING_FIELDS = frozenset({"latency_p50_us", "latency_p99_us"})


def without_timings(doc):
    if isinstance(doc, dict):
        return {k: without_timings(v) for k, v in doc.items() if k not in TIMING_FIELDS}
    if isinstance(doc, list):
        return [without_timings(v) for v in doc]
    return doc


def diff_docs(a, b, path: str = "") -> List[str]:
    """Every path where two JSON documents differ (floats compared exactly)."""
    out: List[str] = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{path}.{k}: only in {'first' if k in a else 'second'}")
            else:
                out += diff_docs(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} vs {len(b)} entries")
        for i, (x, y) in enumerate(zip(a, b)):
            out += diff_docs(x, y, f"{path}[{i}]")
    elif type(a) is not type(b) or a != b:
        out.append(f"{path}: {a!r} != {b!r}")
    return out
