"""The bank shipped in the package: every feature's weights, a card that beats random projection,
within the size budget; and the transfer matrix measured on it."""

import json

import numpy as np

from midbench.features import FEATURES
from midbench.features import affinity as affinities
from midbench.features.bank import FeatureBank, shipped_bank
from midbench.features.selection import select


def test_every_feature_is_shipped_and_beats_random_projection_on_its_own_target():
    directory = shipped_bank()
    bank = FeatureBank(list(FEATURES))
    assert bank.encode(np.zeros((2, 64, 64, 3), np.uint8)).shape == (2, 8 * len(FEATURES), 16, 16)
    assert sum(p.stat().st_size for p in directory.glob("*.pt")) <= 20 * 2**20
    for name in FEATURES:
        card = json.loads((directory / f"{name}.json").read_text())
        assert card["feature"] == name and card["beats_random_projection"]
        assert card["val_error"] < card["random_projection_val_error"]


def test_the_shipped_transfer_matrix_covers_the_bank():
    table = affinities.midbench()
    assert sorted(table.sources) == sorted(FEATURES) and sorted(table.targets) == sorted(FEATURES)
    chosen = select(table.transfers(), table.sources, table.targets, 2)
    assert len(chosen.features) <= 2
