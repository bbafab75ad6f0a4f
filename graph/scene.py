"""The scene the conversation builds: the rig that was stitched, the ego pose, and the partners.

Everything here is small and JSON-like (it goes into every checkpoint): arrays and images never
live in the scene, only the content address (``panorama_key``) of the stitched panorama in the
:class:`chatstitch.graph.store.ArtifactStore` and the paths in the state's ``artifacts``.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from chatstitch.tools.pose import GeoPose, PartnerPosition


class RigRef(BaseModel):
    """Which allow-listed rig was stitched (never a path taken from model text)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    id: str = Field(description="the file registry id, e.g. 'street'")
    name: str
    path: str = Field(description="resolved path of the rig JSON (from the allow-list)")
    cameras: int
    ground_truth: str | None = Field(
        default=None, description="path of the synthetic scene.json next to the rig, when there is one"
    )


class ViewState(BaseModel):
    """The orbit view of a partner's asset (see :class:`chatstitch.tools.view.View`)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    azimuth_deg: float
    elevation_deg: float
    distance_m: float
    roll_deg: float = 0.0
    camera: str | None = Field(default=None, description="the rig camera the view reproduces")


class PartnerState(BaseModel):
    """One partner vehicle as the scene knows it (everything the agents wrote about it)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    id: str
    category: str = "car"
    color: str | None = Field(default=None, description="colour name ('red') or '#rrggbb'")
    rgb: tuple[int, int, int] | None = None
    position: PartnerPosition
    heading_deg: float | None = None
    yaw_deg: float | None = None
    length_m: float = 4.5
    width_m: float = 1.8
    height_m: float = 1.5
    source: str = Field(default="user", description="'user', 'relative' or the partners file id")
    # Relative Pose Measurement
    ego_xyz: tuple[float, float, float] | None = Field(default=None, description="ground point, ego frame")
    distance_m: float | None = None
    pixel: tuple[float, float] | None = Field(default=None, description="[u, v] of the box centre, or None")
    camera: str | None = None
    visible: bool = False
    approximate: bool = False
    marked: bool = False
    hidden: bool | None = Field(default=None, description="hidden behind a building (ground truth), if known")
    # Perspective Measurement
    bbox: tuple[float, float, float, float] | None = None
    boxed: bool = False
    # 3D Asset Management
    asset: str | None = None
    asset_reason: str | None = None
    # 3D Asset View Change
    view: ViewState | None = None
    # Foreground Rendering
    shown: bool = Field(default=True, description="drawn in the picture; False: hidden by the user, kept")
    see_through: bool = False
    opacity: float = Field(default=1.0, ge=0.05, le=1.0)
    rendered: bool | None = Field(default=None, description="drawn by the renderer at the last render")
    render_note: str | None = Field(default=None, description="why it could not be rendered")

    @property
    def drawn_through(self) -> bool:
        """Drawn with its 3D model through what occludes it (see-through, and not hidden by the user)."""
        return self.see_through and self.shown

    def label(self) -> str:
        words = [w for w in (self.color, self.category) if w]
        return f"car {self.id} ({' '.join(words)})" if words else f"car {self.id}"


class Scene(BaseModel):
    """The whole scene; ``revision`` identifies it in the undo history."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    revision: int = 0
    rig: RigRef | None = None
    panorama_key: str | None = None
    method: str | None = None
    ego: GeoPose | None = None
    partners: list[PartnerState] = Field(default_factory=list)
    focus: str | None = Field(default=None, description="the partner 'it' refers to")

    def partner(self, partner_id: str) -> PartnerState | None:
        return next((p for p in self.partners if p.id == str(partner_id)), None)

    def partner_ids(self) -> list[str]:
        return [p.id for p in self.partners]

    def content(self) -> dict:
        """The scene without its revision: two scenes with equal content look the same."""
        return self.model_dump(exclude={"revision"})

    def summary(self) -> dict:
        """A compact JSON-able view for the agents' prompts."""
        return {
            "rig": None if self.rig is None else {"id": self.rig.id, "cameras": self.rig.cameras},
            "stitched": self.panorama_key is not None,
            "method": self.method,
            "ego": None if self.ego is None else self.ego.model_dump(),
            "focus": self.focus,
            "partners": [
                {
                    "id": p.id,
                    "category": p.category,
                    "color": p.color,
                    "asset": p.asset,
                    "visible": p.visible,
                    "centre_seen": p.pixel is not None,
                    "heading_deg": None if p.heading_deg is None else round(p.heading_deg, 1),
                    "yaw_deg": None if p.yaw_deg is None else round(p.yaw_deg, 1),
                    "camera": p.camera,
                    "marked": p.marked,
                    "boxed": p.boxed,
                    "hidden": p.hidden,
                    "shown": p.shown,
                    "see_through": p.see_through,
                    "opacity": p.opacity,
                    "rendered": p.rendered,
                    "size_m": [p.length_m, p.width_m, p.height_m],
                    "ego_xy": None if p.ego_xyz is None else [round(p.ego_xyz[0], 2), round(p.ego_xyz[1], 2)],
                }
                for p in self.partners
            ],
        }


# What a partner's place and size in the panorama depend on: the digests of composites and
# render layers are built from these fields (plus what each layer adds).
PLACEMENT_FIELDS = frozenset(
    {"id", "category", "position", "heading_deg", "yaw_deg", "length_m", "width_m", "height_m"}
)
