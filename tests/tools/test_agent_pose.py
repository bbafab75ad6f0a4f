"""The orientation words every answer uses (``chatstitch.tools.agent_pose.facing_words``)."""

from __future__ import annotations

import pytest

from chatstitch.tools.agent_pose import facing_words


@pytest.mark.parametrize(
    ("heading", "yaw", "words"),
    [
        (75.4, None, "faces 75 degrees from north, clockwise"),
        (-90, 10, "faces 270 degrees from north, clockwise"),  # a heading wins over a yaw
        (None, None, "faces the way we do"),
        (None, 0.3, "faces the way we do"),
        (None, 180, "faces the opposite way to us"),
        (None, -180, "faces the opposite way to us"),  # one answer either side of the wrap
        (None, 30, "faces 30 degrees to the left of our heading"),
        (None, -30, "faces 30 degrees to the right of our heading"),
        (None, 350, "faces 10 degrees to the right of our heading"),
    ],
)
def test_facing_words(heading, yaw, words):
    assert facing_words(heading, yaw) == words


def test_only_two_wheelers_are_drawn_as_their_box_other_kinds_the_bank_lacks_as_a_car():
    """An 'ambulance' (a kind the bank lacks) was drawn as a sedan; a motorbike has no model."""
    from chatstitch.asset_bank import AssetBank
    from chatstitch.graph.scene import PartnerState
    from chatstitch.tools.agent_common import model_for
    from chatstitch.tools.pose import PartnerPosition

    bank, place = AssetBank.default(), PartnerPosition.parse({"ego": [10.0, 0.0]})
    kinds = {
        k: model_for(bank, PartnerState(id="1", category=k, position=place))
        for k in ("ambulance", "car", "motorbike", "van")
    }
    assert kinds == {"ambulance": "sedan", "car": "sedan", "motorbike": None, "van": "van"}
