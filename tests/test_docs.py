"""The documentation's examples keep working: every lqa block in docs/ passes 'lqa check'."""
from __future__ import annotations

import re

import pytest

from lqa import load_text
from tests.conftest import ROOT

BLOCKS = [(doc.name, i, block) for doc in sorted((ROOT / "docs").glob("*.md"))
          for i, block in enumerate(re.findall(r"```lqa\n(.*?)```", doc.read_text(encoding="utf-8"), re.S))]


@pytest.mark.parametrize("doc, index, block", BLOCKS, ids=[f"{d}-{i}" for d, i, _ in BLOCKS])
def test_documented_model_checks(doc, index, block):
    load_text(block, f"{doc}#{index}")


def test_the_docs_have_examples():
    assert len(BLOCKS) >= 10


def test_varela_as_shown_in_the_reference_is_the_shipped_model():
    text = (ROOT / "docs" / "language.md").read_text(encoding="utf-8")
    rules = [ln for ln in (ROOT / "models" / "varela.lqa").read_text().splitlines() if "->" in ln and not ln.startswith("#")]
    for rule in rules:
        assert rule in text, rule
