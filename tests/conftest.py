"""Shared paths and fixtures for the test suite."""
from __future__ import annotations

import pathlib

ROOT = pathlib.Path(__file__).resolve().parent.parent
URDF = {p.stem: str(p) for p in sorted((ROOT / "models" / "urdf").glob("*.urdf"))}
SCENARIOS = ROOT / "scenarios"
ARTIFACTS = ROOT / "tests" / "artifacts"

# ``--regen-golden``: rewrite the golden traces on purpose (see rover_sim.testing)
pytest_plugins = ["tests.conftest_golden"]

# hypothesis draws the same examples on every run: a failure is reproducible, and CI cannot
# fail on a draw the last run did not make (new cases go in as @example)
from hypothesis import settings as _hypothesis_settings  # noqa: E402

_hypothesis_settings.register_profile("rover_sim", derandomize=True)
_hypothesis_settings.load_profile("rover_sim")
