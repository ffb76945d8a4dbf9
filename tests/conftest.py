"""Shared fixtures. Real data lives in ../shared/data beside the checkout; tests skip without it."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
sys.path.insert(0, str(ROOT))


def data_dir(name: str) -> Path:
    """A folder of ../shared/data, or skip the test with a message saying what is missing."""
    path = DATA / name
    if not path.is_dir():
        pytest.skip(f"real data not found: {path} (place the shared data folder beside the checkout)")
    return path


def data_files(name: str, pattern: str = "*.c3d") -> list[Path]:
    path = DATA / name
    return sorted(p for p in path.rglob("*") if p.suffix.lower() == ".c3d") if path.is_dir() else []


@pytest.fixture
def c3d41_dir() -> Path:
    return data_dir("c3d41")


@pytest.fixture
def real_gaps_dir() -> Path:
    return data_dir("real_gaps")
