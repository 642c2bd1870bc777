"""The bank shipped in the package: every feature's weights and card, what the cards record, the
size budget, its margins over the random-projection controls; and the transfer matrix measured on it."""

import json

import numpy as np

from midbench.features import FEATURES
from midbench.features import affinity as affinities
from midbench.features.bank import FeatureBank, shipped_bank
from midbench.features.networks import Encoder, parameter_count, receptive_field
from midbench.features.selection import select
from midbench.features.train import beats_controls

MAX_BANK_BYTES = 50 * 2**20  # benchmark 2.0's budget


def _cards() -> dict[str, dict]:
    return {name: json.loads((shipped_bank() / f"{name}.json").read_text()) for name in FEATURES}


def test_every_feature_is_shipped_within_the_size_budget():
    bank = FeatureBank(list(FEATURES))
    assert bank.encode(np.zeros((2, 64, 64, 3), np.uint8)).shape == (2, 8 * len(FEATURES), 16, 16)
    assert sum(p.stat().st_size for p in shipped_bank().glob("*.pt")) <= MAX_BANK_BYTES


def test_the_cards_record_data_architecture_and_controls():
    encoder = Encoder()
    for name, card in _cards().items():
        assert card["feature"] == name
        assert card["data"]["learn"]["split"] == "vision" and card["data"]["learn"]["buildings"] >= 100
        assert card["data"]["learn"]["frames"] >= 10_000 and card["data"]["val"]["split"] == "val"
        assert not set(card["data"]["learn"]["building_names"]) & set(card["data"]["select"]["building_names"])
        assert card["architecture"]["parameters"] == parameter_count(encoder)
        assert card["architecture"]["receptive_field_px"] == receptive_field(encoder) >= 64
        controls = [c["val_error"] for c in card["random_projection"]]
        assert len(controls) == 3 and card["random_projection_val_range"] == [min(controls), max(controls)]
        assert card["beats_random_projection"] == beats_controls(card["val_error"], controls)
        assert card["val_error"] < card["random_projection_val_error"]  # below the controls' mean, every feature


def test_every_feature_beats_its_controls_outside_their_spread():
    """Benchmark 2.0's bar, met by the bank trained at 6,000 steps (at 2,000, class_scene's margin was
    inside the controls' spread: benchmarks/feature_bank_2.0/steps2000/README.md)."""
    beaten = [name for name, card in _cards().items() if card["beats_random_projection"]]
    assert len(beaten) == len(FEATURES), sorted(set(FEATURES) - set(beaten))


def test_the_shipped_transfer_matrix_covers_the_bank():
    table = affinities.midbench()
    assert sorted(table.sources) == sorted(FEATURES) and sorted(table.targets) == sorted(FEATURES)
    chosen = select(table.transfers(), table.sources, table.targets, 2)
    assert len(chosen.features) <= 2
