"""When two names look the same: :func:`skeleton`, after Unicode TR39's confusable skeletons.

Two names with one skeleton read alike on a page: ``scratch`` and ``ѕсгатсһ`` (Cyrillic letters),
``Alice`` and ``alice``, ``bob1`` and ``bobl``, ``rn`` and ``m``. The store refuses a user name
whose skeleton another user's has, and results refuse an agent name that looks like a zoo control's
without being it (issue 38). Each character goes to an ASCII look-alike where Unicode's confusables
table (the ``confusable-homoglyphs`` package) has one, then case is folded and ASCII's own
look-alikes are merged.
"""

from __future__ import annotations

import functools
import unicodedata

# The zoo's control agents (``midbench.baselines.agents.FIXED``): names no other agent may look like.
CONTROL_AGENTS = ("scratch", "blind", "random_projection", "pixels", "random_actions")
ASCII_LOOK_ALIKES = (("rn", "m"), ("vv", "w"), ("1", "l"), ("i", "l"), ("|", "l"), ("0", "o"), ("_", "-"))


@functools.lru_cache(maxsize=4096)
def _ascii_look_alike(character: str) -> str:
    """An ASCII character Unicode lists as confusable with ``character`` (following the table up to
    three steps, or through the character's capital), or the character itself."""
    from confusable_homoglyphs import confusables

    current = character
    for _ in range(3):
        if current.isascii():
            return current
        found = confusables.is_confusable(current, preferred_aliases=["latin"], greedy=True)
        homoglyphs = [h["c"] for h in found[0]["homoglyphs"]] if found else []
        if not homoglyphs:
            break
        current = next((h for h in homoglyphs if h.isascii()), homoglyphs[0])
    if current.isascii():
        return current
    if character.upper() != character:  # Cyrillic т is listed only beside small capital T; its capital, beside T
        capital = _ascii_look_alike(character.upper())
        if capital.isascii():
            return capital.lower()
    return character


def skeleton(name: str) -> str:
    """What ``name`` looks like: equal skeletons, names a reader cannot tell apart."""
    text = "".join(_ascii_look_alike(c) for c in unicodedata.normalize("NFKC", name)).casefold()
    for look_alike, canonical in ASCII_LOOK_ALIKES:
        text = text.replace(look_alike, canonical)
    return text
