"""Marking partners on a panorama: the Perspective Measurement agent's drawing tool.

Each partner's box is projected (``tools.perspective``) and drawn as a 3D wireframe (hidden edges
dashed), its enclosing 2D box, a marker at its centre and a label with id, category and distance.
Partners that no camera sees are reported, never silently dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chatstitch.rendering.overlay import Style, draw_box_2d, draw_marker, draw_wireframe
from chatstitch.stitching.panorama import Panorama
from chatstitch.tools.partners import Partner
from chatstitch.tools.perspective import BoxProjection, project_box
from chatstitch.tools.pose import GeoPose

PARTNER_COLOUR_BGR = (0, 215, 255)
APPROXIMATE_COLOUR_BGR = (0, 140, 255)


@dataclass(frozen=True)
class Mark:
    partner: Partner
    projection: BoxProjection

    @property
    def label(self) -> str:
        prefix = "~" if self.projection.approximate else ""
        return f"#{self.partner.id} {self.partner.category} {prefix}{self.projection.distance_m:.0f} m"


def measure_partners(panorama: Panorama, partners: list[Partner], ego: GeoPose | None) -> list[Mark]:
    """Project every partner's box; raises InputError for a partner whose position is impossible."""
    return [Mark(p, project_box(panorama, p.box(ego))) for p in partners]


def draw_marks(image: np.ndarray, marks: list[Mark], wraps: bool) -> np.ndarray:
    """Draw each visible mark on a copy of the (H, W, 3) uint8 panorama."""
    out = image
    for mark in marks:
        projection = mark.projection
        if not projection.visible:
            continue
        colour = APPROXIMATE_COLOUR_BGR if projection.approximate else PARTNER_COLOUR_BGR
        style = Style(color=colour)
        edges = [np.asarray(edge, dtype=np.float64) for edge in projection.edges]
        out = draw_wireframe(out, edges, style, hidden=projection.edge_hidden, wraps=wraps)
        out = draw_box_2d(out, projection.bbox, style, wraps=wraps)
        if projection.mark_pixel is not None:
            out = draw_marker(out, projection.mark_pixel, style, label=mark.label, wraps=wraps)
    return out
