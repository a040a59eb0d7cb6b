"""The mutation bank (test/mutants.yaml, run by ``make mutants``) against the tree as it is:
every planted bug's snippet still occurs exactly once in its file and names tests that exist,
and every safety rule has a mutant. A refactor that moves a guarded line breaks this test
rather than silently emptying the bank. (The bank itself is run by ``make mutants`` only.)"""

from __future__ import annotations

from pathlib import Path

from mutants import RULES, SAFETY_RULES, Mutant, check_bank, load_bank
import pytest


def test_every_snippet_of_the_bank_matches_its_file_once() -> None:
    bank = load_bank()
    assert check_bank(bank) == []


def test_the_bank_covers_every_safety_rule_with_thirty_mutants_or_more() -> None:
    bank = load_bank()
    assert len(bank) >= 30
    assert set(SAFETY_RULES) <= {m.rule for m in bank} <= set(RULES)


def test_a_snippet_that_no_longer_matches_is_reported(tmp_path: Path) -> None:
    m = Mutant(id='gone', rule='pacing', file='x.py', original='a = 1\n', replacement='a = 2\n',
               tests=('test/test_pace.py',))
    (tmp_path / 'x.py').write_text('a = 1\na = 1\n')
    assert check_bank([m], tmp_path) == ['gone: original snippet found 2 times in x.py',
                                         'gone: no test file test/test_pace.py']
    bad = tmp_path / 'bank.yaml'
    bad.write_text('- {id: x, rule: nonsense, file: f, original: a, replacement: b, '
                   'tests: [test/t.py]}\n')
    with pytest.raises(ValueError, match="rule 'nonsense'"):
        load_bank(bad)
