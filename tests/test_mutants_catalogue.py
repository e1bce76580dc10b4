"""The mutation catalogue (tools/mutants.py) must stay applicable: every mutant's original
snippet occurs in its file (exactly once unless it picks an occurrence), every group's file and
tests exist. A refactor that moves code without moving its mutants fails here, not silently in
tools/mutate.py runs that nobody reads."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import mutants  # noqa: E402


def test_every_mutant_applies_to_its_file():
    stale = []
    for m in mutants.MUTANTS:
        src = (ROOT / mutants.GROUPS[m.group].path).read_text()
        n = src.count(m.original)
        if n == 0 or (m.occurrence == 0 and n != 1) or m.occurrence >= max(n, 1):
            stale.append((m.id, n))
        assert m.original != m.mutated, m.id
    assert not stale, f"mutants whose original snippet is gone or ambiguous: {stale}"


def test_groups_name_existing_files_and_tests():
    for name, g in mutants.GROUPS.items():
        assert (ROOT / g.path).is_file(), name
        for t in g.tests:
            assert (ROOT / t.split("::")[0]).exists(), (name, t)


def test_mutant_ids_are_unique():
    ids = [m.id for m in mutants.MUTANTS]
    assert len(ids) == len(set(ids))
