"""Shared fixtures.  The session starts with an incremental `make codegen` (a no-op when the
generated library is up to date), so tests never run against a stale build."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def run_scenario(tmp_path: Path, scenario: str, extra: str = "") -> tuple[dict, Path]:
    """`python -m runtime.simulate` on a built-in scenario (with `extra` TOML over it: a file that
    extends it) in a subprocess, as a user runs it; returns (summary.json, the run folder)."""
    import subprocess
    import sys

    src = scenario
    if extra:
        src = tmp_path / f"{scenario}_variant.toml"
        src.write_text(f'extends = "{scenario}"\n{extra}\n')
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "runtime.simulate", "--scenario", str(src), "--out", str(out), "--quiet",
                        "--no-animate"], cwd=REPO, capture_output=True, text=True, timeout=1200)
    assert r.returncode in (0, 1), r.stderr
    return json.loads((out / "summary.json").read_text()), out


def pytest_sessionstart(session):
    if hasattr(session.config, "workerinput"):  # a pytest-xdist worker: the controller has built it
        return
    from codegen.__main__ import main

    if main([]) != 0:
        pytest.exit("`make codegen` failed; see the messages above", returncode=2)


@pytest.fixture(scope="session")
def dog():
    import generated

    return generated.load("vision60")


@pytest.fixture(scope="session")
def human():
    import generated

    return generated.load("human")


def oracle_for(model):
    from oracle import Oracle

    return Oracle(REPO / model.info["urdf"], model.coordinates, model.info["frame_defs"], model.floating_base, model.mimic)


@pytest.fixture(scope="session")
def dog_oracle(dog):
    return oracle_for(dog)


@pytest.fixture(scope="session")
def human_oracle(human):
    return oracle_for(human)


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)
