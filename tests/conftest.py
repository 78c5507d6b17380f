"""Shared fixtures: the reference material in ../shared (tests skip when it is absent)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
BUSBICE_DIR = SHARED / "reference" / "busbice2014"


@pytest.fixture(scope="session")
def busbice_dir() -> Path:
    if not (BUSBICE_DIR / "touch50_food250.npz").exists():
        pytest.skip("../shared/reference/busbice2014 is not present")
    return BUSBICE_DIR


@pytest.fixture(scope="session")
def busbice_connectome(busbice_dir):
    """The Busbice 2014 connectome, built from its edge CSV in cells.txt order."""
    from worminator.connectome.types import Connectome

    cells = [line.strip() for line in (busbice_dir / "cells.txt").read_text().splitlines() if line.strip()]
    with open(busbice_dir / "busbice2014_edges.csv", newline="") as fh:
        rows = [(r["pre"], r["post"], float(r["weight"])) for r in csv.DictReader(fh)]
    return Connectome.from_edges(rows, cells=cells, name="busbice2014", source=str(busbice_dir))


@pytest.fixture(scope="session")
def busbice_trace(busbice_dir):
    return dict(np.load(busbice_dir / "touch50_food250.npz"))
