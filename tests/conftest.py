"""Shared fixtures: the study's reference data lives beside the checkout, never inside it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REFERENCE_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "reference"


def _require(path: Path) -> Path:
    if not path.exists():
        pytest.fail(f"reference file {path} is missing: the tests need ../shared/reference/")
    return path


@pytest.fixture(scope="session")
def reference_rao_path() -> Path:
    return _require(REFERENCE_DIR / "kcs_rao_mdlhydrod.csv")


@pytest.fixture(scope="session")
def authors_histories() -> dict[str, np.ndarray]:
    with np.load(_require(REFERENCE_DIR / "authors_histories.npz")) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="session")
def paper_tables_path() -> Path:
    return _require(REFERENCE_DIR / "paper_tables.csv")
