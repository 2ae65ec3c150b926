"""Anthropometric segment data (Winter 1990) and link chains built from it.

Source: D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 2nd
ed., Wiley 1990, Table 4.1 (segment mass as a fraction of body mass, COM
position as a fraction of segment length from the proximal end, radius of
gyration about the COM as a fraction of segment length) and Fig. 4.1 (segment
lengths as fractions of body height, after Drillis & Contini). The paper's case
study uses these measures (its ref. [21]).

Both legs are lumped into the sagittal plane: the leg segments carry twice the
one-leg mass fraction. A :class:`Link` is a rigid segment above a hinge; a
:class:`Chain` is the support (feet) plus N moving links, bottom to top.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from declab.errors import ParameterError, check_range

__all__ = [
    "WINTER_SEGMENTS",
    "Chain",
    "Link",
    "SegmentFractions",
    "dip",
    "humanoid",
    "merge_links",
    "n_link",
    "sip",
]


@dataclass(frozen=True)
class SegmentFractions:
    """One row of Winter's Table 4.1 plus its length from Fig. 4.1.

    Attributes:
        mass: Segment mass / body mass (one side for limbs).
        length: Segment length / body height.
        com: COM distance from the proximal end / segment length.
        gyration: Radius of gyration about the COM / segment length.
    """

    mass: float
    length: float
    com: float
    gyration: float


#: Winter (1990), Table 4.1 (mass, COM, radius of gyration) and Fig. 4.1
#: (lengths). Foot length 0.152 H; ankle height 0.039 H, knee 0.285 H, hip
#: (greater trochanter) 0.530 H, shoulder (glenohumeral) 0.818 H, top of head
#: 1.000 H. HAT: head, arms and trunk, greater trochanter to glenohumeral joint.
#: ``hat_to_vertex`` is the HAT's hip-to-top-of-head distance (for the head
#: site: the vestibular organs sit near the top of the HAT link).
WINTER_SEGMENTS: dict[str, SegmentFractions] = {
    "foot": SegmentFractions(mass=0.0145, length=0.152, com=0.50, gyration=0.475),
    "shank": SegmentFractions(mass=0.0465, length=0.285 - 0.039, com=0.433, gyration=0.302),
    "thigh": SegmentFractions(mass=0.100, length=0.530 - 0.285, com=0.433, gyration=0.323),
    "hat": SegmentFractions(mass=0.678, length=0.818 - 0.530, com=0.626, gyration=0.496),
    # Trunk (greater trochanter to glenohumeral joint), both arms hanging at its sides.
    "trunk": SegmentFractions(mass=0.497, length=0.818 - 0.530, com=0.50, gyration=0.30),
    "arm": SegmentFractions(mass=0.050, length=0.818 - 0.530, com=0.530, gyration=0.368),
    # Head and neck from the shoulder line to the vertex; COM at the ear canal
    # (about eye height, 0.936 H), i.e. (0.936 - 0.818) / 0.182 of its length.
    "head_neck": SegmentFractions(mass=0.081, length=1.0 - 0.818, com=0.648, gyration=0.495),
}

ANKLE_HEIGHT = 0.039  # fraction of body height, Winter Fig. 4.1
HAT_TO_VERTEX = 1.0 - 0.530  # hip to top of head, fraction of body height
#: Vestibular organs (inner ear) at about eye height, 0.936 H (Winter Fig. 4.1).
HEAD_SENSOR_HEIGHT = 0.936


@dataclass(frozen=True)
class Link:
    """A rigid sagittal link above a hinge joint.

    Attributes:
        name: Link name, e.g. ``"shank"``; columns are ``<name>_angle_space``.
        joint: Name of the hinge below the link, e.g. ``"ankle"``.
        mass: kg.
        length: Distance from this link's joint to the next joint up (or to the
            top of the link for the top link), m.
        com: COM distance from the joint along the link, m.
        inertia: Moment of inertia about the COM (medio-lateral axis), kg m^2.
        width: Drawing radius for the MuJoCo capsule, m (visual only).
    """

    name: str
    joint: str
    mass: float
    length: float
    com: float
    inertia: float
    width: float = 0.06

    def __post_init__(self) -> None:
        f = f"link {self.name!r}"
        check_range(f"{f}.mass", self.mass, 0.0, 500.0, lo_open=True)
        check_range(f"{f}.length", self.length, 0.0, 3.0, lo_open=True)
        check_range(f"{f}.com", self.com, 0.0, self.length)
        check_range(f"{f}.inertia", self.inertia, 0.0, 200.0, lo_open=True)
        check_range(f"{f}.width", self.width, 0.0, 1.0, lo_open=True)


@dataclass(frozen=True)
class Chain:
    """The support (feet fixed to the platform) plus moving links, bottom to top.

    Attributes:
        links: Moving links, bottom (ankle) to top; the top link carries the head.
        head_height: Height of the head sensor site above the top link's joint, m.
        ankle_height: Ankle axis height above the sole (platform surface), m.
        foot_length: Foot length, m (for drawing and the COP range).
        foot_mass: Mass of both feet, kg (fixed to the platform; no dynamics).
        height: Body height, m; ``mass``: body mass, kg (for metadata).
    """

    links: tuple[Link, ...]
    head_height: float
    ankle_height: float = 0.07
    foot_length: float = 0.26
    foot_mass: float = 2.2
    height: float = 1.76
    mass: float = 76.0
    name: str = "chain"

    def __post_init__(self) -> None:
        if not self.links:
            raise ParameterError("body.links", [], "at least one moving link")
        if len(self.links) > 12:
            raise ParameterError("body.links", len(self.links), "at most 12 moving links")
        for kind, names in (("link", self.link_names), ("joint", self.joint_names)):
            if len(set(names)) != len(names):
                raise ParameterError(f"body.{kind}s", names, f"unique {kind} names")
        check_range("body.head_height", self.head_height, 0.0, 3.0, lo_open=True)
        check_range("body.ankle_height", self.ankle_height, 0.0, 0.5, lo_open=True)

    @property
    def n(self) -> int:
        """Number of moving links (= joints = DEC modules)."""
        return len(self.links)

    @property
    def link_names(self) -> list[str]:
        return [link.name for link in self.links]

    @property
    def joint_names(self) -> list[str]:
        return [link.joint for link in self.links]

    @property
    def body_mass_above_ankle(self) -> float:
        """Total mass of the moving links, kg."""
        return sum(link.mass for link in self.links)

    def joint_index(self, joint: str) -> int:
        """Index (0 = lowest) of a joint, with a clear error for an unknown name."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            raise ParameterError("joint", joint, "one of " + ", ".join(self.joint_names)) from None

    def link_index(self, link: str) -> int:
        """Index (0 = lowest moving link) of a link, with a clear error."""
        try:
            return self.link_names.index(link)
        except ValueError:
            raise ParameterError("link", link, "one of " + ", ".join(self.link_names)) from None


def _segment(name: str, joint: str, key: str, height: float, mass: float, legs: int) -> Link:
    s = WINTER_SEGMENTS[key]
    length = s.length * height
    m = s.mass * mass * legs
    return Link(
        name=name,
        joint=joint,
        mass=m,
        length=length,
        com=s.com * length,
        inertia=m * (s.gyration * length) ** 2,
        width=0.05 if key in ("shank", "thigh") else 0.12,
    )


def merge_links(name: str, joint: str, parts: list[Link], top_length: float | None = None) -> Link:
    """Merge collinear links (stacked end to end, upright) into one rigid link.

    The merged COM is the mass-weighted mean; the inertia about it follows the
    parallel-axis theorem. ``top_length`` overrides the merged length (e.g. the
    top link's length to the top of the head).
    """
    mass = sum(p.mass for p in parts)
    offsets, z = [], 0.0
    for p in parts:
        offsets.append(z)
        z += p.length
    com = sum(p.mass * (o + p.com) for p, o in zip(parts, offsets, strict=True)) / mass
    inertia = sum(
        p.inertia + p.mass * (o + p.com - com) ** 2 for p, o in zip(parts, offsets, strict=True)
    )
    width = max(p.width for p in parts)
    return Link(name, joint, mass, z if top_length is None else top_length, com, inertia, width)


def _check_body(height: float, mass: float) -> None:
    check_range("body.height_m", height, 0.5, 2.5)
    check_range("body.mass_kg", mass, 10.0, 250.0)


def _chain(name: str, links: list[Link], height: float, mass: float) -> Chain:
    foot = WINTER_SEGMENTS["foot"]
    # The top link is drawn to the top of the head; the head site (vestibular
    # organs) sits at eye height.
    base_of_top = sum(link.length for link in links[:-1])
    head_above_top_joint = (HEAD_SENSOR_HEIGHT - ANKLE_HEIGHT) * height - base_of_top
    return Chain(
        links=tuple(links),
        head_height=head_above_top_joint,
        ankle_height=ANKLE_HEIGHT * height,
        foot_length=foot.length * height,
        foot_mass=2 * foot.mass * mass,
        height=height,
        mass=mass,
        name=name,
    )


def _hat(height: float, mass: float, name: str = "hat", joint: str = "hip") -> Link:
    hat = _segment(name, joint, "hat", height, mass, 1)
    return replace(hat, length=HAT_TO_VERTEX * height)


def humanoid(height: float = 1.76, mass: float = 76.0) -> Chain:
    """The paper's four-link humanoid: feet (fixed), shank, thigh, HAT.

    Joints ankle, knee, hip (N = 3 DEC modules), Winter anthropometrics.
    """
    _check_body(height, mass)
    links = [
        _segment("shank", "ankle", "shank", height, mass, 2),
        _segment("thigh", "knee", "thigh", height, mass, 2),
        _hat(height, mass),
    ]
    return _chain("humanoid", links, height, mass)


def dip(height: float = 1.76, mass: float = 76.0) -> Chain:
    """Double inverted pendulum: legs (shank + thigh, rigid knee) and HAT."""
    _check_body(height, mass)
    shank = _segment("shank", "ankle", "shank", height, mass, 2)
    thigh = _segment("thigh", "knee", "thigh", height, mass, 2)
    legs = merge_links("legs", "ankle", [shank, thigh])
    return _chain("dip", [legs, _hat(height, mass)], height, mass)


def sip(height: float = 1.76, mass: float = 76.0) -> Chain:
    """Single inverted pendulum: the whole body above the ankle as one link."""
    _check_body(height, mass)
    h = humanoid(height, mass)
    shank, thigh, hat = h.links
    hat_to_shoulder = replace(hat, length=WINTER_SEGMENTS["hat"].length * height)
    top = shank.length + thigh.length + HAT_TO_VERTEX * height
    body = merge_links("body", "ankle", [shank, thigh, hat_to_shoulder], top_length=top)
    return _chain("sip", [body], height, mass)


def n_link(n: int, height: float = 1.76, mass: float = 76.0) -> Chain:
    """A chain of ``n`` moving links (1..6) from Winter's segments.

    1: SIP; 2: DIP; 3: the paper's humanoid; 4: shank, thigh, trunk (with
    arms), head-neck; 5: as 4 with the trunk split at mid-length into lower
    and upper trunk; 6: shank, thigh, the trunk in thirds (pelvis, abdomen,
    thorax), head-neck. Splitting the trunk uses equal mass per unit
    length with the COM at mid-part and radius of gyration 0.3 of the part's
    length (Winter gives no sub-trunk gyration data; an approximation).
    """
    check_range("body.n_links", n, 1, 6)
    if n == 1:
        return sip(height, mass)
    if n == 2:
        return dip(height, mass)
    if n == 3:
        return humanoid(height, mass)
    _check_body(height, mass)
    shank = _segment("shank", "ankle", "shank", height, mass, 2)
    thigh = _segment("thigh", "knee", "thigh", height, mass, 2)
    trunk_len = WINTER_SEGMENTS["trunk"].length * height
    trunk_mass = (WINTER_SEGMENTS["trunk"].mass + 2 * WINTER_SEGMENTS["arm"].mass) * mass
    hn = WINTER_SEGMENTS["head_neck"]
    head_len = hn.length * height
    head_mass = hn.mass * mass
    head_inertia = head_mass * (hn.gyration * head_len) ** 2
    head = Link("head", "neck", head_mass, head_len, hn.com * head_len, head_inertia, 0.09)
    if n == 4:
        parts = [("trunk", "hip", 1.0)]
    elif n == 5:
        parts = [("lower_trunk", "hip", 0.5), ("upper_trunk", "lumbar", 0.5)]
    else:
        parts = [
            ("pelvis", "hip", 1 / 3),
            ("abdomen", "lumbar", 1 / 3),
            ("thorax", "thoracic", 1 / 3),
        ]
    trunk_links = []
    for name, joint, frac in parts:
        ln, m = trunk_len * frac, trunk_mass * frac
        trunk_links.append(Link(name, joint, m, ln, ln / 2, m * (0.3 * ln) ** 2, 0.13))
    return _chain(f"{n}-link", [shank, thigh, *trunk_links, head], height, mass)


def upright_heights(chain: Chain) -> list[float]:
    """Height of each joint above the ankle axis in upright stance, m, shape (N,)."""
    out, z = [], 0.0
    for link in chain.links:
        out.append(z)
        z += link.length
    return out


def total_com_height(chain: Chain) -> float:
    """Body COM height above the ankle axis, upright, m."""
    z = upright_heights(chain)
    m = chain.body_mass_above_ankle
    return sum(link.mass * (zj + link.com) for link, zj in zip(chain.links, z, strict=True)) / m
