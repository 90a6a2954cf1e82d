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
    section = _section((ROOT / "docs" / "fmus.md").read_text(),
                       "Both flavors follow one contract", "**Same numbers.**")
    suite = (ROOT / "tests" / "test_fmu_contract.py").read_text()
    gaps = re.search(r"does not meet|expected failures? (cases|marks)|are accepted|"
                     r"only with `loggingOn=true`", section)
    assert bool(gaps) == ("xfail" in suite), gaps
    assert "wrong FMI state" in section and "fmi2Error" in section


README = (ROOT / "README.md").read_text()


def _names_between(text: str, start: str, end: str) -> list[str]:
    return re.findall(r"`([a-z_]+)`", _section(text, start, end))


def test_the_readme_is_a_guide_not_a_lab_notebook():
    """No issue numbers, dates of work or commit hashes; about 300 lines (results, campaigns
    and history are in docs/)."""
    assert not re.search(r"\bissues? #?\d+", README, re.I)
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b", README)
    assert not re.search(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b", README)
    assert "this stop" not in README
    assert len(README.splitlines()) <= 330


def test_the_cases_and_scenarios_it_names_are_the_packages():
    from lanekeep.study.cases import CONTROLLER_SETS, PLANT_SETS
    from lanekeep.study.scenarios import SCENARIOS

    assert _names_between(README, "The SSP's\ncontroller cases are", "its plant sets") == \
        list(CONTROLLER_SETS)
    assert _names_between(README, "its plant sets are", "\n`lanekeep design`") == \
        list(PLANT_SETS)
    assert _names_between(README, "The\nscenarios are", ". The report") == list(SCENARIOS)


def test_every_document_it_links_exists():
    for target in re.findall(r"\]\(([^)#]+)\)", README):
        assert (ROOT / target).exists(), target
    index = (ROOT / "docs" / "index.md").read_text()
    for target in re.findall(r"\]\(([^)#]+)\)", index):
        assert (ROOT / "docs" / target).exists(), target
