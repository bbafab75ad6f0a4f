"""Partner vehicles as the user (or a V2X feed) reports them, and their boxes in the ego frame.

A partners file is JSON: ``{"partners": [{"id": 7, "category": "suv", "position": {"gps": {"lat": ..,
"lon": ..}}, "heading_deg": 92, "length_m": 4.7, "width_m": 1.9, "height_m": 1.7, "colour": "red"}]}``.
``position`` is any ``PartnerPosition`` (gps, ego or enu) of the point on the ground under the box
centre; ``heading_deg`` is clockwise from north (with ``ego`` positions it may be ``yaw_deg`` instead,
counter-clockwise from ego x).
"""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from chatstitch.errors import InputError, validation_message
from chatstitch.tools.perspective import PartnerBox
from chatstitch.tools.pose import GeoPose, PartnerPosition, heading_to_ego_yaw, partner_to_ego


class Partner(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    id: int | str
    category: str = Field(default="car", min_length=1, max_length=40)
    position: PartnerPosition
    heading_deg: float | None = Field(default=None, description="clockwise from north")
    yaw_deg: float | None = Field(default=None, description="counter-clockwise from ego x (ego positions)")
    length_m: float = Field(default=4.5, gt=0.5, le=30)
    width_m: float = Field(default=1.8, gt=0.3, le=10)
    height_m: float = Field(default=1.5, gt=0.3, le=10)
    colour: str | None = None

    @model_validator(mode="after")
    def _one_orientation(self) -> Partner:
        if self.heading_deg is not None and self.yaw_deg is not None:
            raise ValueError("give heading_deg (from north) or yaw_deg (in the ego frame), not both")
        return self

    def box(self, ego: GeoPose | None) -> PartnerBox:
        """The partner's 3D box in the ego frame (refuses impossible places, see tools.pose)."""
        x, y, z = partner_to_ego(ego, self.position)
        if self.yaw_deg is not None:
            yaw = self.yaw_deg
        elif self.heading_deg is not None:
            if ego is None:
                raise InputError(
                    f"partner {self.id}: heading_deg needs the ego's heading; give yaw_deg instead"
                )
            yaw = heading_to_ego_yaw(ego.heading_deg, self.heading_deg)
        else:
            yaw = 0.0
        return PartnerBox(
            center=(x, y, z + self.height_m / 2),
            length_m=self.length_m,
            width_m=self.width_m,
            height_m=self.height_m,
            yaw_deg=yaw,
        )


class PartnersFile(BaseModel):
    model_config = ConfigDict(extra="forbid")

    partners: list[Partner] = Field(max_length=200)

    @model_validator(mode="after")
    def _unique_ids(self) -> PartnersFile:
        ids = [str(p.id) for p in self.partners]
        repeated = sorted({i for i in ids if ids.count(i) > 1})
        if repeated:
            raise ValueError(f"duplicate partner ids: {', '.join(repeated)}")
        return self


def load_partners(path: str | Path) -> list[Partner]:
    """Read and validate a partners JSON file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: partners file not found")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return PartnersFile.model_validate(data).partners
    except json.JSONDecodeError as error:
        raise InputError(f"{path}: not valid JSON ({error})") from None
    except ValidationError as error:
        raise InputError(validation_message(error, str(path))) from None
