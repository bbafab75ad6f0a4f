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
