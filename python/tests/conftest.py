"""Fixtures of the dhs_pirnn tests: the repository's tiny network and study files, the
``xtask`` binary (built by cargo when needed) and a small identified PI-GRU."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import dhs_pirnn as dp

ROOT = Path(__file__).resolve().parents[2]
TINY = ROOT / "tests" / "fixtures" / "tiny"


def _target_dir() -> Path:
    env = os.environ.get("CARGO_TARGET_DIR")
    return Path(env) if env else ROOT / "target"


@pytest.fixture(scope="session")
def xtask() -> Path:
    """The release xtask binary of this checkout (what ``cargo xtask`` runs), built if stale."""
    subprocess.run(
        ["cargo", "build", "--release", "--quiet", "-p", "xtask"], cwd=ROOT, check=True
    )
    exe = _target_dir() / "release" / "xtask"
    assert exe.is_file(), exe
    return exe


@pytest.fixture(scope="session")
def tiny_network() -> dp.Network:
    return dp.load_network(TINY / "network.toml")


@pytest.fixture(scope="session")
def tiny_data(tiny_network: dp.Network) -> dict[str, np.ndarray]:
    """600 MPRBS samples of the tiny plant (seed 3)."""
    return dp.generate_mprbs(tiny_network, 600, 3, config=TINY / "mprbs.toml")


@pytest.fixture(scope="session")
def tiny_identified(tiny_network: dp.Network, tiny_data: dict[str, np.ndarray]) -> dp.Identified:
    """The tiny PI-GRU config trained for 15 epochs (seed 2)."""
    return dp.identify(
        tiny_network, tiny_data, TINY / "train" / "pi_gru.toml", seed=2, epochs=15
    )


@pytest.fixture(scope="session")
def tiny_model(tiny_identified: dp.Identified) -> dp.Model:
    return tiny_identified.model()
