"""The generated parts of the README and docs/ are current, and every block has its summary."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from training import docs


@pytest.mark.parametrize("page", docs.PAGES)
def test_page_is_current(page: str) -> None:
    text = (docs.ROOT / page).read_text()
    assert docs.render_page(text) == text, f"{page} is stale: run python -m training.docs"


def test_every_block_is_used_and_has_its_summary() -> None:
    marker = re.compile(r"<!-- generated: ([\w-]+) -->")
    used = {m for page in docs.PAGES for m in marker.findall((docs.ROOT / page).read_text())}
    assert used == set(docs.BLOCKS), f"blocks defined but unused or used but undefined: {used ^ set(docs.BLOCKS)}"
    for name, block in docs.BLOCKS.items():
        assert (docs.RESULTS / block.source).is_file(), f"{name}: docs/results/{block.source} is not committed"


def test_a_stale_block_is_rewritten_and_an_unknown_one_named() -> None:
    stale = "a\n<!-- generated: bench -->\nold figures\n<!-- end generated: bench -->\nb\n"
    new = docs.render_page(stale)
    assert "old figures" not in new and "env-steps/s" in new and new.startswith("a\n") and new.endswith("b\n")
    with pytest.raises(KeyError, match="unknown generated block 'nope'"):
        docs.render_page("<!-- generated: nope -->\n<!-- end generated: nope -->\n")


def test_readme_stays_a_front_door() -> None:
    assert len((docs.ROOT / "README.md").read_text().splitlines()) <= 250


def test_where_things_live_names_files_that_exist() -> None:
    """Every module the README's table names exists (a bare name is relative to the row's first path's folder)."""
    text = (docs.ROOT / "README.md").read_text()
    table = text[text.index("## Where things live"):text.index("## Documentation")]
    rows = [line for line in table.splitlines() if line.startswith("| ") and "`" in line.split("|")[-2]]
    assert len(rows) >= 10
    for row in rows:
        paths = re.findall(r"`([\w./*-]+(?:\.py|/))`", row.split("|")[-2])
        assert paths, row
        base = Path(paths[0]).parent if paths[0].endswith(".py") else Path(paths[0])
        for p in paths:
            candidates = [docs.ROOT / p, docs.ROOT / base / p]
            assert any(c.exists() for c in candidates), f"README names {p!r}, which does not exist ({row[:60]}...)"
