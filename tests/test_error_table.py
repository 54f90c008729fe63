"""docs/errors.md is the table of tests/error_cases.py: every case gives its typed error (or warning) with a
one-line message, and the page is exactly what the cases render (``GELNET_WRITE_DOCS=1`` rewrites it)."""

import os
from pathlib import Path

import pytest

from error_cases import CASES, render, run_case

DOC = Path(__file__).resolve().parents[1] / "docs" / "errors.md"


@pytest.fixture(scope="module")
def messages(tmp_path_factory):
    rows = []
    for k, case in enumerate(CASES):
        tmp = tmp_path_factory.mktemp(f"case{k}")
        rows.append((case, run_case(case, tmp)))
    return rows


@pytest.mark.parametrize("k", range(len(CASES)), ids=[f"{c.category}:{c.bad_input}" for c in CASES])
def test_case_gives_typed_one_line_outcome(messages, k):
    case, message = messages[k]
    assert message and "\n" not in message
    assert "Traceback" not in message


def test_errors_page_is_generated_from_the_cases(messages):
    text = render(messages)
    if os.environ.get("GELNET_WRITE_DOCS"):
        DOC.write_text(text)
    assert DOC.read_text() == text, "docs/errors.md is stale: run GELNET_WRITE_DOCS=1 pytest tests/test_error_table.py"
