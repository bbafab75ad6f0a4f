"""Choosing an asset and a colour from a description; checking ids that a model proposes."""

from __future__ import annotations

import pytest

from chatstitch.asset_bank.bank import AssetBank
from chatstitch.asset_bank.manifest import COLOURS
from chatstitch.asset_bank.selection import MIN_SCORE, parse_colour, select_asset, validate_asset_id
from chatstitch.errors import InputError


@pytest.fixture(scope="module")
def bank() -> AssetBank:
    return AssetBank.load()


@pytest.mark.parametrize(
    ("description", "asset_id", "colour"),
    [
        ("a red SUV", "suv", "red"),
        ("the milk truck", "cesium_milk_truck", None),
        ("something like a jeep", "jeep1", None),
        ("the E300 model", "sedan", None),
        ("a white sedan", "sedan", "white"),
        ("blue pickup", "pickup", "blue"),
        ("bus", "bus", None),
        ("a pickup truck", "pickup", None),
        ("a truck", "truck", None),
        ("a yellow school bus", "bus", "yellow"),
        ("a lorry", "truck", None),
        ("a yellow taxi", "sedan", "yellow"),
        ("a police car", "sedan", None),
        ("a grey minivan", "van", "grey"),
        ("a gray hatchback", "hatchback", "grey"),
        ("an off-road vehicle", "jeep1", None),
        ("Toyota Camry", "sedan", None),
        ("a Mercedes Sprinter", "van", None),
        ("a Tesla Model Y in silver", "suv", "silver"),
        ("the Cesium Milk Truck", "cesium_milk_truck", None),
        ("a delivery truck", "cesium_milk_truck", None),
        ("Car 7 is a red SUV at 39.9571 N 116.3107 E heading 92 degrees, 4.7 m long", "suv", "red"),
        ("dark blue hatchbak", "hatchback", "dark blue"),
        ("a crimson coupe-like saloon", "sedan", "red"),
        ("jeep1", "jeep1", None),
        ("an orange box truck", "truck", "orange"),
        ("a red car", "sedan", "red"),
    ],
)
def test_descriptions_pick_the_expected_asset(bank, description, asset_id, colour):
    selection = select_asset(bank, description)
    assert selection.asset_id == asset_id, selection.reason
    assert (selection.colour.name if selection.colour else None) == colour
    assert selection.score >= MIN_SCORE
    assert asset_id in selection.reason
    assert selection == select_asset(bank, description)  # deterministic


@pytest.mark.parametrize(
    "description",
    ["a dragon", "a spaceship", "a horse", "a boat", "a tree", "", "   ", "a couch", "the thing over there"],
)
def test_no_good_match_gives_no_asset(bank, description):
    selection = select_asset(bank, description)
    assert selection.asset_id is None
    assert selection.reason.startswith("no good match")
    assert "ids:" in selection.reason  # it says what there is instead


def test_colour_without_a_vehicle(bank):
    selection = select_asset(bank, "make it blue")
    assert selection.asset_id is None and selection.colour is not None
    assert selection.colour.rgb == COLOURS["blue"]


def test_stand_in_is_explained(bank):
    selection = select_asset(bank, "the E300 model")
    assert selection.stand_in
    assert "no exact 'e300' model" in selection.reason and "stands in" in selection.reason
    exact = select_asset(bank, "a sedan")
    assert not exact.stand_in and exact.score > selection.score


def test_not_recolourable_asset_says_so(bank):
    selection = select_asset(bank, "a red jeep")
    assert selection.asset_id == "jeep1" and selection.colour.name == "red"
    assert selection.colour_applies is False
    assert "not recolourable" in selection.reason
    assert select_asset(bank, "a red suv").colour_applies is True


def test_longest_phrase_wins_and_alternatives_are_listed(bank):
    selection = select_asset(bank, "milk truck")
    assert selection.asset_id == "cesium_milk_truck"
    # "truck" was used by "milk truck", so the box truck does not also claim it
    assert "truck" not in [a.asset_id for a in selection.alternatives]
    generic = select_asset(bank, "a truck")
    assert "cesium_milk_truck" in [a.asset_id for a in generic.alternatives]


def test_weak_and_tied_matches_are_flagged(bank):
    selection = select_asset(bank, "a delivery vehicle")
    assert selection.asset_id is not None
    assert "weak match" in selection.reason.lower()
    assert "Tied with" in selection.reason


def test_parse_colour_variants():
    assert parse_colour("a #ff8800 car")[0].rgb == (255, 136, 0)
    assert parse_colour("navy blue van")[0].name == "navy"
    light = parse_colour("light blue")[0]
    assert light.name == "light blue" and all(a >= b for a, b in zip(light.rgb, COLOURS["blue"]))
    assert parse_colour("a car") == (None, [])
    assert parse_colour("red and white bus")[0].name == "red"


def test_validate_asset_id(bank):
    assert validate_asset_id(bank, "suv") == "suv"
    assert validate_asset_id(bank, " Jeep1 ") == "jeep1"
    assert validate_asset_id(bank, "cesium-milk-truck") == "cesium_milk_truck"
    with pytest.raises(InputError, match="valid ids: sedan"):
        validate_asset_id(bank, "dragon")
    with pytest.raises(InputError, match="did you mean 'jeep1'"):
        validate_asset_id(bank, "jeep")
    with pytest.raises(InputError, match="looks like a file path.*valid ids"):
        validate_asset_id(bank, "meshes/suv.glb")
    with pytest.raises(InputError, match="valid ids"):
        validate_asset_id(bank, None)
    with pytest.raises(InputError, match="text"):
        select_asset(bank, None)  # type: ignore[arg-type]
