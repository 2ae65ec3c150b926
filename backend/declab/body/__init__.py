"""The body: anthropometric link chains and their MuJoCo model."""

from declab.body.anthropometry import (
    WINTER_SEGMENTS,
    Chain,
    Link,
    dip,
    humanoid,
    merge_links,
    n_link,
    sip,
    total_com_height,
    upright_heights,
)
from declab.body.model import BodyModel, SupportDrive, build_model

__all__ = [
    "WINTER_SEGMENTS",
    "BodyModel",
    "Chain",
    "Link",
    "SupportDrive",
    "build_model",
    "dip",
    "humanoid",
    "merge_links",
    "n_link",
    "sip",
    "total_com_height",
    "upright_heights",
]
