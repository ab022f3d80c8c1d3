"""Shared fixtures: the reference vectors of the independent high-accuracy implementation."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

VECTORS_PATH = Path(__file__).parent / "fixtures" / "vectors.json"


@pytest.fixture(scope="session")
def vectors() -> dict:
    """shared/spec/vectors.json, copied into the repo so that tests never read ../shared."""
    return json.loads(VECTORS_PATH.read_text())
