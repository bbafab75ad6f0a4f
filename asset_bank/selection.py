"""Pick an asset (and a colour) for a free-text description, deterministically and explainably.

``select_asset(bank, "a red SUV")`` reads the description as lower-case words and matches, longest
phrase first (so "pickup truck" is one phrase and its "truck" does not also count for the box
truck), against each asset's vocabulary in the manifest. Each kind of match has a fixed score:

======================  =====  =====================================================
match                   score  example
======================  =====  =====================================================
asset id                 1.00  "jeep1", "cesium milk truck"
asset name               0.95  "Cesium Milk Truck"
alias (phrase)           0.80  "milk truck", "suv"; +0.05 a word beyond the first, at most 0.90
category name            0.75  "truck" (every asset of that category)
stand-in model name      0.70  "e300": a generic asset standing in for a real model; +0.05 a word
keyword                  0.50  "delivery", "car"
near-miss spelling       0.55  "hatchbak" -> alias "hatchback" (one word of 5+ letters)
======================  =====  =====================================================

An asset's score is its best match, plus 0.01 for each further matched phrase (at most +0.04);
ties go to the asset listed first in the bank. Below :data:`MIN_SCORE` (0.5) nothing is chosen:
``asset_id`` is None and ``reason`` says so; there is never a silent default car. Colour words
(:data:`chatstitch.asset_bank.manifest.COLOURS`, a few synonyms, "dark"/"light" before one, or
``#rrggbb``) give ``colour``; ``colour_applies`` says whether the chosen asset can be recoloured.
"""

from __future__ import annotations

import difflib
import re

from pydantic import BaseModel, ConfigDict, Field

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.asset_bank.manifest import COLOURS, AssetEntry, NamedColour, check_asset_id, looks_like_path
from chatstitch.errors import InputError

MIN_SCORE = 0.5
"""Lowest score that selects an asset."""

SCORES = {"id": 1.0, "name": 0.95, "alias": 0.80, "category": 0.75, "stand_in": 0.70, "keyword": 0.50}
FUZZY_SCORE = 0.55

COLOUR_SYNONYMS = {
    "gray": "grey",
    "golden": "gold",
    "violet": "purple",
    "crimson": "red",
    "scarlet": "red",
    "turquoise": "teal",
    "aqua": "cyan",
    "tan": "beige",
    "cream": "beige",
    "burgundy": "maroon",
    "navy blue": "navy",
    "sky blue": "light blue",
    "lime": "light green",
}

_KIND_WORDS = {
    "id": "is the id of",
    "name": "is the name of",
    "alias": "is an alias of",
    "category": "is the category of",
    "stand_in": "is a model that is stood in for by",
    "keyword": "is a keyword of",
    "fuzzy": "is close to",
}


class Alternative(BaseModel):
    """Another candidate asset and why it scored."""

    model_config = ConfigDict(frozen=True)

    asset_id: str
    score: float
    reason: str


class Selection(BaseModel):
    """The outcome of :func:`select_asset`."""

    model_config = ConfigDict(frozen=True)

    description: str
    asset_id: str | None = Field(description="the chosen asset, or None when nothing matches well")
    colour: NamedColour | None = Field(default=None, description="the colour asked for, if any")
    colour_applies: bool | None = Field(
        default=None, description="whether the chosen asset can take the colour (None: no colour or no asset)"
    )
    score: float = Field(description="0..1: how well the chosen asset matches (see the module doc)")
    stand_in: bool = Field(default=False, description="the asset is a generic stand-in for a named model")
    reason: str
    alternatives: list[Alternative] = Field(default_factory=list)

    @property
    def rgb(self) -> tuple[int, int, int] | None:
        return None if self.colour is None else self.colour.rgb


def _words(text: str) -> list[str]:
    return re.findall(r"[a-z0-9]+", text.lower())


# --------------------------------------------------------------------------- colours


def _shade(rgb: tuple[int, int, int], modifier: str | None) -> tuple[int, int, int]:
    if modifier == "dark":
        return tuple(int(round(c * 0.55)) for c in rgb)  # type: ignore[return-value]
    if modifier == "light":
        return tuple(int(round(c + (255 - c) * 0.5)) for c in rgb)  # type: ignore[return-value]
    return rgb


def parse_colour(text: str) -> tuple[NamedColour | None, list[str]]:
    """The colour named in ``text`` (the first one) and the words it used (``(None, [])`` if none).

    Knows :data:`COLOURS`, :data:`COLOUR_SYNONYMS`, "dark"/"light" before a colour, and ``#rrggbb``.
    """
    hex_match = re.search(r"#([0-9a-fA-F]{6})\b", text)
    if hex_match:  # an explicit code wins over colour words
        value = hex_match.group(1).lower()
        rgb = (int(value[0:2], 16), int(value[2:4], 16), int(value[4:6], 16))
        return NamedColour(name=f"#{value}", rgb=rgb), []
    words = _words(text)
    for i, word in enumerate(words):
        two = " ".join(words[i : i + 2])
        if two in COLOUR_SYNONYMS:
            name, used = COLOUR_SYNONYMS[two], words[i : i + 2]
        elif word in COLOURS:
            name, used = word, [word]
        elif word in COLOUR_SYNONYMS:
            name, used = COLOUR_SYNONYMS[word], [word]
        else:
            continue
        modifier = None
        if name.startswith(("light ", "dark ")):
            modifier, name = name.split(" ", 1)
        elif i > 0 and words[i - 1] in ("dark", "light"):
            modifier = words[i - 1]
            used = [modifier, *used]
        label = f"{modifier} {name}" if modifier else name
        return NamedColour(name=label, rgb=_shade(COLOURS[name], modifier)), used
    return None, []


# --------------------------------------------------------------------------- vocabulary


def _vocabulary(entries: list[AssetEntry]) -> dict[tuple[str, ...], list[tuple[int, str]]]:
    """phrase (words) -> [(asset index, kind)], the best kind per asset."""
    rank = {kind: -score for kind, score in SCORES.items()}
    vocab: dict[tuple[str, ...], dict[int, str]] = {}

    def put(phrase: str, index: int, kind: str) -> None:
        key = tuple(_words(phrase))
        if not key:
            return
        per_asset = vocab.setdefault(key, {})
        if index not in per_asset or rank[kind] < rank[per_asset[index]]:
            per_asset[index] = kind

    for index, entry in enumerate(entries):
        put(entry.id.replace("_", " "), index, "id")
        put(entry.id, index, "id")
        put(entry.name, index, "name")
        put(entry.category, index, "category")
        for alias in entry.aliases:
            put(alias, index, "alias")
        for model in entry.stand_in_for:
            put(model, index, "stand_in")
        for keyword in entry.keywords:
            put(keyword, index, "keyword")
    return {key: sorted(per.items()) for key, per in vocab.items()}


def _phrase_score(kind: str, n_words: int) -> float:
    base = SCORES[kind]
    if kind in ("alias", "stand_in"):
        return min(base + 0.05 * (n_words - 1), base + 0.10)
    return base


def select_asset(bank: AssetBank, description: str) -> Selection:
    """The asset (and colour) that best fits ``description``; ``asset_id`` None when none fits.

    See the module docstring for the scores. Deterministic: the same bank and text give the same
    selection, reason and alternatives.
    """
    if not isinstance(description, str):
        raise InputError(f"asset description must be text, got {type(description).__name__}")
    entries = bank.entries()
    colour, colour_words = parse_colour(description)
    words = _words(description)
    colour_set = set(colour_words)
    vocab = _vocabulary(entries)
    max_len = max((len(k) for k in vocab), default=1)

    # (asset index) -> list of (score, kind, phrase)
    hits: dict[int, list[tuple[float, str, str]]] = {}
    i = 0
    while i < len(words):
        matched = False
        for n in range(min(max_len, len(words) - i), 0, -1):
            key = tuple(words[i : i + n])
            if key in vocab and not (n == 1 and key[0] in colour_set):
                for index, kind in vocab[key]:
                    hits.setdefault(index, []).append((_phrase_score(kind, n), kind, " ".join(key)))
                i += n
                matched = True
                break
        if not matched:
            word = words[i]
            if len(word) >= 5 and word not in colour_set:
                singles = [k[0] for k in vocab if len(k) == 1 and len(k[0]) >= 5]
                close = difflib.get_close_matches(word, singles, n=1, cutoff=0.85)
                if close:
                    for index, _kind in vocab[(close[0],)]:
                        hits.setdefault(index, []).append((FUZZY_SCORE, "fuzzy", f"{word}~{close[0]}"))
            i += 1

    scored = []
    for index, matches in hits.items():
        matches.sort(key=lambda m: (-m[0], m[2]))
        best = matches[0][0]
        total = min(best + 0.01 * min(len(matches) - 1, 4), 1.0)
        scored.append((round(total, 4), index, matches))
    scored.sort(key=lambda item: (-item[0], item[1]))

    def explain(entry: AssetEntry, matches: list[tuple[float, str, str]]) -> str:
        parts = []
        for score, kind, phrase in matches:
            if kind == "fuzzy":
                typed, known = phrase.split("~")
                parts.append(f"'{typed}' is close to '{known}' ({score:.2f})")
            else:
                parts.append(f"'{phrase}' {_KIND_WORDS[kind]} {entry.id} ({score:.2f})")
        return "; ".join(parts)

    alternatives = [
        Alternative(asset_id=entries[index].id, score=score, reason=explain(entries[index], matches))
        for score, index, matches in scored[1:6]
    ]
    colour_note = f" Colour: {colour.name} {list(colour.rgb)}." if colour else ""

    if not scored or scored[0][0] < MIN_SCORE:
        if scored:
            best_score, best_index, best_matches = scored[0]
            why = (
                f"the best candidate, {entries[best_index].id}, scores only {best_score:.2f} "
                f"({explain(entries[best_index], best_matches)}), below {MIN_SCORE}"
            )
        else:
            why = "none of its words names a category or a model in the bank"
        categories = sorted({e.category for e in entries})
        return Selection(
            description=description,
            asset_id=None,
            colour=colour,
            colour_applies=None,
            score=scored[0][0] if scored else 0.0,
            reason=(
                f"no good match for {description!r}: {why}. Known categories: {', '.join(categories)}; "
                f"ids: {', '.join(bank.ids)}.{colour_note}"
            ),
            alternatives=[
                Alternative(asset_id=entries[i].id, score=s, reason=explain(entries[i], m))
                for s, i, m in scored[:5]
            ],
        )

    score, index, matches = scored[0]
    entry = entries[index]
    best_kind = matches[0][1]
    stand_in = best_kind == "stand_in"
    reason = f"{entry.id} ({entry.name}, {entry.category}), score {score:.2f}: {explain(entry, matches)}."
    if stand_in:
        model = matches[0][2]
        reason += (
            f" The bank has no exact '{model}' model; {entry.id} is a generic {entry.category} that stands"
            f" in for it."
        )
    elif best_kind in ("keyword", "fuzzy"):
        reason += " A weak match (no name, alias or category of the asset was given)."
    if len(scored) > 1 and scored[1][0] == score:
        reason += f" Tied with {entries[scored[1][1]].id}; {entry.id} comes first in the bank."
    colour_applies = None
    if colour is not None:
        colour_applies = entry.recolourable
        if entry.recolourable:
            reason += f" Colour: {colour.name} {list(colour.rgb)}."
        else:
            reason += (
                f" Colour {colour.name} was asked for, but {entry.id} is textured and not recolourable;"
                f" it keeps its own colours ({entry.default_colour.name})."
            )
    return Selection(
        description=description,
        asset_id=entry.id,
        colour=colour,
        colour_applies=colour_applies,
        score=score,
        stand_in=stand_in,
        reason=reason,
        alternatives=alternatives,
    )


def validate_asset_id(bank: AssetBank, asset_id: object) -> str:
    """An asset id proposed by a model or a user, checked against ``bank``; returns the bank's id.

    Surrounding spaces, upper case, spaces and hyphens are forgiven (``" Jeep1 "`` -> ``"jeep1"``);
    a path-like id or an unknown one is an ``InputError`` listing the valid ids.
    """
    if not isinstance(asset_id, str):
        raise InputError(f"asset id must be text, got {asset_id!r}; valid ids: {', '.join(bank.ids)}")
    if looks_like_path(asset_id.strip()):
        raise InputError(
            f"asset id {asset_id!r} looks like a file path; asset ids are slugs, never paths; "
            f"valid ids: {', '.join(bank.ids)}"
        )
    candidate = re.sub(r"[\s\-]+", "_", asset_id.strip().lower())
    if candidate in bank:
        return candidate
    try:
        check_asset_id(candidate)
    except InputError as error:
        raise InputError(f"{error}; valid ids: {', '.join(bank.ids)}") from None
    close = difflib.get_close_matches(candidate, bank.ids, n=3, cutoff=0.5)
    hint = f" did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise InputError(f"unknown asset id {asset_id!r};{hint} valid ids: {', '.join(bank.ids)}")
