"""The suite tests the installed wheel, never the source tree beside it."""

import pathlib

import drcbf

_here = pathlib.Path(__file__).resolve().parents[1]
if pathlib.Path(drcbf.__file__).resolve().is_relative_to(_here):
    raise RuntimeError(
        f"drcbf was imported from the source tree ({drcbf.__file__}), not the installed "
        "wheel: run pytest from python/tests (scripts/test-python does)"
    )
