"""Shared helpers: build models from text and run them without the CLI."""
from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"


@pytest.fixture
def model_text():
    """Write model text to a temporary .lqa file and return its path."""
    def write(tmp_path: Path, text: str, name: str = "m.lqa") -> Path:
        p = tmp_path / name
        p.write_text(textwrap.dedent(text).lstrip("\n"))
        return p
    return write
