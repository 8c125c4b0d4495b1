"""PEP 517 backend of the drcbf package: maturin's, after making sure MuJoCo is
where the Rust build looks for it.

The build links against MuJoCo 3.17.0. A checkout that ran scripts/fetch-mujoco
has it in .mujoco/; otherwise it is taken from the `mujoco` wheel, a build
requirement, and laid out the same way (the library, its `libmujoco.so` link and
the headers). Nothing is downloaded here beyond what pip installs.
"""

import importlib.util
import os
import pathlib
import shutil

import maturin
from maturin import (  # noqa: F401  (the hooks pip calls)
    get_requires_for_build_sdist,
    get_requires_for_build_wheel,
    prepare_metadata_for_build_wheel,
)

VERSION = "3.17.0"
ROOT = pathlib.Path(__file__).resolve().parents[2]


def _provision_mujoco():
    if os.environ.get("MUJOCO_DYNAMIC_LINK_DIR"):
        return
    dest = ROOT / ".mujoco"
    lib = dest / "lib"
    if (lib / f"libmujoco.so.{VERSION}").is_file() and (dest / "include" / "mujoco" / "mujoco.h").is_file():
        return
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("drcbf: the mujoco wheel is not installed in the build environment")
    wheel_dir = pathlib.Path(list(spec.submodule_search_locations)[0])
    src = wheel_dir / f"libmujoco.so.{VERSION}"
    if not src.is_file():
        raise RuntimeError(f"drcbf: {src} not found (mujoco=={VERSION} is required)")
    lib.mkdir(parents=True, exist_ok=True)
    shutil.copy2(src, lib / src.name)
    link = lib / "libmujoco.so"
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(src.name)
    if (wheel_dir / "include").is_dir():
        shutil.rmtree(dest / "include", ignore_errors=True)
        shutil.copytree(wheel_dir / "include", dest / "include")


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    _provision_mujoco()
    return maturin.build_wheel(wheel_directory, config_settings, metadata_directory)


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    _provision_mujoco()
    return maturin.build_editable(wheel_directory, config_settings, metadata_directory)


def build_sdist(sdist_directory, config_settings=None):
    return maturin.build_sdist(sdist_directory, config_settings)


for _hook in ("get_requires_for_build_editable", "prepare_metadata_for_build_editable"):
    if hasattr(maturin, _hook):
        globals()[_hook] = getattr(maturin, _hook)
