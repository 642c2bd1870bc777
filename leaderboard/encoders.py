"""An encoder card attached to a leaderboard entry: what an ``encoder:<NAME>`` entry's frozen
encoder is (``midbench submit --encoder FILE`` builds it from the encoder file): its name, its
parameter count, the file's SHA-256, the frames' size and the output's shape.

Like the curves, a card is self-reported (the board shows it as the submitter's) and enters no
statistic; the store checks it is well-formed and names the entry it is attached to.
"""

from __future__ import annotations

import json
import re

FIELDS = ("name", "parameters", "sha256", "resolution", "output")
MAX_CARD_BYTES = 4096
MAX_PARAMETERS = 10**13
NAME = re.compile(r"[A-Za-z0-9_.\-]{1,40}")  # an encoder file's NAME (midbench.features.encoder_file)


class EncoderCardError(ValueError):
    """A card that cannot be attached, with the reason."""


def entry_name(card: dict) -> str:
    """The agent name of the entries this card describes: ``encoder:<name>``, ``@<size>px`` off 64."""
    return f"encoder:{card['name']}" + ("" if card["resolution"] == 64 else f"@{card['resolution']}px")


def parse_encoder_card(text: bytes | str, agent: str) -> dict:
    """The card, checked field by field and against the ``agent`` name of its entry."""
    if len(text) > MAX_CARD_BYTES:
        raise EncoderCardError(f"the encoder card is {len(text)} bytes; at most {MAX_CARD_BYTES} are taken")
    try:
        card = json.loads(text)
    except (ValueError, UnicodeDecodeError):
        raise EncoderCardError("the encoder card is not JSON") from None
    if not isinstance(card, dict) or sorted(card) != sorted(FIELDS):
        got = sorted(card) if isinstance(card, dict) else type(card).__name__
        raise EncoderCardError(f"an encoder card is an object with exactly {list(FIELDS)}; got {got}")

    def whole(value, low, high) -> bool:
        return isinstance(value, int) and not isinstance(value, bool) and low <= value <= high

    problems = []
    if not isinstance(card["name"], str) or not NAME.fullmatch(card["name"]):
        problems.append("name: 1 to 40 letters, digits, '_', '-' or '.'")
    if not whole(card["parameters"], 0, MAX_PARAMETERS):
        problems.append(f"parameters: an integer from 0 to {MAX_PARAMETERS}")
    if not isinstance(card["sha256"], str) or not re.fullmatch(r"[0-9a-f]{64}", card["sha256"]):
        problems.append("sha256: 64 lowercase hex digits")
    if not whole(card["resolution"], 16, 512):
        problems.append("resolution: an integer from 16 to 512")
    output = card["output"]
    if not (isinstance(output, list) and len(output) in (1, 3) and all(whole(n, 1, 10**6) for n in output)):
        problems.append("output: the per-frame shape, [D] or [C, h, w]")
    if problems:
        raise EncoderCardError("the encoder card has bad fields: " + "; ".join(problems))
    if entry_name(card) != agent:
        raise EncoderCardError(f"the entry is agent {agent!r}; this card describes {entry_name(card)!r}")
    return card
