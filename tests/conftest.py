"""Shared fixtures.  The session starts with an incremental `make codegen` (a no-op when the
generated library is up to date), so tests never run against a stale build."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def pytest_sessionstart(session):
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
