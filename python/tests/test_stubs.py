"""The type stubs and annotations against the installed package: mypy's stubtest
compares drcbf/_drcbf.pyi with the native module (names, signatures, defaults), and
mypy checks the pure-Python modules against those stubs."""

import subprocess
import sys

import pytest

pytest.importorskip("mypy")


def _mypy(*args):
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=600)


def test_stubs_match_the_native_module():
    r = _mypy("mypy.stubtest", "drcbf._drcbf")
    assert r.returncode == 0, r.stdout + r.stderr


def test_the_package_type_checks_against_its_stubs():
    r = _mypy("mypy", "-p", "drcbf", "--ignore-missing-imports")
    assert r.returncode == 0, r.stdout + r.stderr
