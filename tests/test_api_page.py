"""docs/api.md is generated from ``fiberlab.__all__`` and the docstrings: it cannot drift."""

from pathlib import Path

import fiberlab
from fiberlab._apidoc import api_page

PAGE = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def test_committed_api_page_is_the_generated_one():
    assert PAGE.read_text(encoding="utf-8") == api_page(), (
        "docs/api.md is stale: run `python -m fiberlab._apidoc > docs/api.md`"
    )


def test_api_page_lists_every_public_name_once():
    text = api_page()
    for name in fiberlab.__all__[1:]:
        assert text.count(f"| `{name}` |") == 1, name
