"""Facts the README states that the code can check."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _section(text: str, start: str, end: str) -> str:
    i = text.index(start)
    return text[i:text.index(end, i)]


def test_the_contract_section_claims_no_gap_the_suite_does_not_mark():
    """The README said the pythonfmu flavor accepts calls in the wrong FMI state and that
    the suite marks those cases as expected failures; it refuses them (measured) and the
    suite has no expected failure. The section may claim a gap only when the suite marks
    one."""
    section = _section((ROOT / "README.md").read_text(), "Both flavors follow one contract",
                       "**Same numbers.**")
    suite = (ROOT / "tests" / "test_fmu_contract.py").read_text()
    gaps = re.search(r"does not meet|expected failures? (cases|marks)|are accepted|"
                     r"only with `loggingOn=true`", section)
    assert bool(gaps) == ("xfail" in suite), gaps
    assert "wrong FMI state" in section and "fmi2Error" in section
