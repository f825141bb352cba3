"""Every shipped agent has a model card, current with its card.json and the comparison's summary."""

from __future__ import annotations

import json

import yaml

from training import cards
from training.export import shipped_agents
from training.loading import AGENTS_DIR


def test_every_shipped_agent_has_a_current_card() -> None:
    current = cards.cards()
    assert {p.parent for p in current} == {AGENTS_DIR / n for n in shipped_agents()}
    stale = [str(p) for p, text in current.items() if not p.exists() or p.read_text() != text]
    assert not stale, f"stale model cards (run python -m training.cards): {stale}"


def test_card_header_is_hub_metadata() -> None:
    summary = json.loads(cards.COMPARE.read_text())
    for path, text in cards.cards().items():
        assert text.startswith("---\n")
        meta = yaml.safe_load(text.split("---\n")[1])
        name = str(path.parent.relative_to(AGENTS_DIR))
        card = json.loads((path.parent / "card.json").read_text())
        assert meta["library_name"] == "stable-baselines3"
        assert {"reinforcement-learning", "deep-reinforcement-learning", "stable-baselines3"} <= set(meta["tags"])
        (result,) = meta["model-index"][0]["results"]
        assert result["dataset"]["name"] == card["env_id"] and result["task"]["type"] == "reinforcement-learning"
        success = result["metrics"][0]
        assert success["type"] == "success_rate"
        if name in summary["policies"]:  # the comparison's figure, with its criterion and starts
            paper = summary["criteria"][0][0]
            assert success["value"] == round(100 * summary["policies"][name][paper][0], 1)
            assert "1000 starts of seed 12345" in success["name"] and "0.1 deg, 0.01 deg/s" in success["name"]
        for section in ("## Interface", "## Training", "## Results against the analytic law and the bound",
                        "## Known limits", "## How to load it"):
            assert section in text, (name, section)
        assert card["command"].split(" --")[0] in text and str(card["git_commit"]) in text
