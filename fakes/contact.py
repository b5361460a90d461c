"""Where the gripper first touches the true scene along a motion: pure geometry, checkable by hand.

Solids (all lengths m):

* Gripper, in the TCP frame (TCP at the finger tips, z along the fingers): the closed fingers are
  the cylinder ``rho <= envelope_diameter/2, -length <= z <= 0``; behind them the stop plate,
  ``rho <= stop_face_diameter/2, -length - PLATE_THICKNESS <= z <= -length`` (its front, at
  ``z = -length``, is the stop face that rests flush on the core front at the end of an insertion);
  behind that the gripper body, ``rho <= BODY_DIAMETER/2``, back to the flange.
* Reel, in the reel frame (origin at the centre of the core front circle, z into the reel): the
  annular solid ``core_inner/2 <= rho <= outer/2, 0 <= z <= thickness``. Core tube and winding are
  one solid with a common front face; the core tube is the part ``rho <= core_outer/2``.

Contact test: sample points on the gripper's edges and surfaces are tested against every reel
solid, and points on every reel's circular edges against the gripper solid; that catches every
first contact of two near-coaxial cylinder sets (edge on face, edge on edge, face on face). Along a
path the first colliding parameter is bracketed with steps of at most :data:`MAX_STEP` of travel of
any gripper point and bisected to :data:`TOLERANCE`; the motion stops at the last free pose.

Contact kinds: ``flush`` (stop face meets the front face of the reel whose bore holds the finger
tips: the planned end of an insertion), ``annulus`` (fingers hit the front face of a core tube),
``face`` (anything hits the wound face, an outer edge or another reel's face), ``inner_wall``
(fingers touch a bore wall or the bore's edge from inside).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pinocchio as pin

from cell.config import FingerConfig
from fakes.scene import Reel, ReelSpec, Scene

PLATE_THICKNESS = 0.010  # m, stop plate behind the fingers
BODY_DIAMETER = 0.09  # m, gripper body between the stop plate and the flange
DEFAULT_BODY_LENGTH = 0.13  # m, stop plate back face to flange (0.20 m TCP minus 0.06 m fingers, less the plate)
MAX_STEP = 0.004  # m, largest travel of any gripper point between two tested poses
TOLERANCE = 2e-6  # m, bisection bracket on the contact distance
KINDS = ("flush", "annulus", "face", "inner_wall")

_RIM_SAMPLES = 256
_SURFACE_TOL = 5e-4  # m, a contact this close to a front face counts as on that face


@dataclass(frozen=True)
class GripperGeometry:
    """The gripper solid: fingers, stop plate and body radii (m) and axial extents (m, behind the tips)."""

    finger_radius: float
    length: float
    stop_radius: float
    body_radius: float = BODY_DIAMETER / 2
    body_length: float = DEFAULT_BODY_LENGTH
    plate_thickness: float = PLATE_THICKNESS

    @classmethod
    def from_fingers(cls, fingers: FingerConfig, tcp_length: float | None = None) -> "GripperGeometry":
        """From the finger config; ``tcp_length`` (flange to tips, m) sets the body length."""
        body = DEFAULT_BODY_LENGTH if tcp_length is None else max(
            tcp_length - fingers.length_m - PLATE_THICKNESS, 0.0)
        return cls(fingers.envelope_diameter_m / 2, fingers.length_m, fingers.stop_face_diameter_m / 2,
                   body_length=body)

    @property
    def back(self) -> float:
        """Distance, m, from the tips back to the flange end of the body."""
        return self.length + self.plate_thickness + self.body_length

    @property
    def radius(self) -> float:
        """Largest radius of the gripper solid, m."""
        return max(self.finger_radius, self.stop_radius, self.body_radius)

    def in_front_of(self, tcp2reel: pin.SE3) -> bool:
        """Whether the whole gripper lies in front of the reel's front plane (z < 0): a cheap no-contact test."""
        t, a = tcp2reel.translation, tcp2reel.rotation[:, 2]
        z_max = max(t[2], t[2] - self.back * a[2]) + self.radius * float(np.sqrt(max(1.0 - a[2] ** 2, 0.0)))
        return z_max < 0.0

    @property
    def reach(self) -> float:
        """Radius of a sphere about the TCP that holds the whole gripper, m."""
        return float(np.hypot(self.back, self.radius))

    def cylinders(self) -> list[tuple[int, float, float, float]]:
        """The solid as coaxial cylinders ``(part, radius, z0, z1)`` in the TCP frame (m, z0 < z1 <= 0):
        part 1 the fingers, 2 the stop plate, 3 the body (when it has a length)."""
        plate_back = -self.length - self.plate_thickness
        parts = [(1, self.finger_radius, -self.length, 0.0), (2, self.stop_radius, plate_back, -self.length)]
        if self.body_length > 0.0:
            parts.append((3, self.body_radius, plate_back - self.body_length, plate_back))
        return parts

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Part index per point (TCP frame, (N, 3)): 0 outside, 1 fingers, 2 stop plate, 3 body."""
        z = points[:, 2]
        rho2 = points[:, 0] ** 2 + points[:, 1] ** 2
        part = np.zeros(len(points), dtype=int)
        for k, radius, z0, z1 in self.cylinders():
            below_top = z <= z1 if k == 1 else z < z1  # the tips' face is the fingers'
            part[(z >= z0) & below_top & (rho2 <= radius * radius)] = k
        return part


@dataclass(frozen=True)
class Contact:
    """First contact along a path: travel ``distance`` (m, to the last free pose), ``kind``, the reel hit."""

    distance: float
    kind: str
    reel: Reel
    point2base: np.ndarray  # (3,) the touching point, base frame


def _circle(radius: float, z: float, n: int = _RIM_SAMPLES) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), np.full(n, z)])


@lru_cache(maxsize=16)
def gripper_samples(g: GripperGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Sample points of the gripper (TCP frame, (N, 3)) and the part of each (1 fingers, 2 plate, 3 body)."""
    pts, parts = [], []

    def add(p: np.ndarray, part: int) -> None:
        pts.append(p)
        parts.append(np.full(len(p), part))

    rf, L = g.finger_radius, g.length
    add(_circle(rf, 0.0), 1)  # tip rim
    for r in np.linspace(0.0, rf, 5)[1:-1]:
        add(_circle(r, 0.0, 64), 1)  # tip face
    add(np.zeros((1, 3)), 1)
    for z in np.linspace(0.0, -L, max(int(np.ceil(L / 0.002)), 2) + 1)[1:]:
        add(_circle(rf, z, 64), 1)  # finger side
    front = -L
    for r in np.arange(rf, g.stop_radius, 0.002):
        add(_circle(r, front, 128), 2)  # stop face
    add(_circle(g.stop_radius, front), 2)
    add(_circle(g.stop_radius, front - g.plate_thickness), 2)
    back = front - g.plate_thickness
    if g.body_length > 0:
        if g.body_radius > g.stop_radius:
            for r in np.arange(g.stop_radius, g.body_radius, 0.002):
                add(_circle(r, back, 128), 3)
        for z in np.linspace(back, back - g.body_length, max(int(np.ceil(g.body_length / 0.01)), 1) + 1):
            add(_circle(g.body_radius, z, 64), 3)
    return np.vstack(pts), np.concatenate(parts)


# Reel edge circles: (name, radius attribute, at back face)
_RIM_NAMES = ("bore_front", "bore_back", "outer_front", "outer_back")


@lru_cache(maxsize=64)
def _reel_rims(spec: ReelSpec) -> tuple[np.ndarray, np.ndarray]:
    """Points on the reel's four circular edges (reel frame, (N, 3)) and the rim index of each."""
    ri, R, T = spec.core_inner_diameter / 2, spec.outer_diameter / 2, spec.thickness
    rims = [_circle(ri, 0.0), _circle(ri, T), _circle(R, 0.0), _circle(R, T)]
    return np.vstack(rims), np.repeat(np.arange(4), _RIM_SAMPLES)


def _inside_reel(spec: ReelSpec, p: np.ndarray) -> np.ndarray:
    """Whether points ``p`` (reel frame, (N, 3)) lie inside the reel's annular solid."""
    rho2 = p[:, 0] ** 2 + p[:, 1] ** 2
    return ((p[:, 2] >= 0.0) & (p[:, 2] <= spec.thickness)
            & (rho2 >= (spec.core_inner_diameter / 2) ** 2) & (rho2 <= (spec.outer_diameter / 2) ** 2))


def _axis_in_bore(spec: ReelSpec, tcp2reel: pin.SE3, z_tcp: float) -> bool:
    """Whether the finger axis point at TCP depth ``z_tcp`` (m, <= 0) lies inside this reel's bore."""
    p = tcp2reel.act(np.array([0.0, 0.0, z_tcp]))
    return bool(0.0 < p[2] <= spec.thickness and p[0] ** 2 + p[1] ** 2 < (spec.core_inner_diameter / 2) ** 2)


def _fingers_in_bore(spec: ReelSpec, tcp2reel: pin.SE3, g: "GripperGeometry") -> bool:
    """Whether the fingers just in front of the stop face are inside this reel's bore."""
    return _axis_in_bore(spec, tcp2reel, -g.length + 0.5 * min(g.length, spec.thickness))


class Obstacles:
    """The reels of a scene as obstacles, with their base poses precomputed (``exclude``: reels to ignore)."""

    def __init__(self, scene: Scene, exclude: tuple[Reel, ...] = ()) -> None:
        self.reels = [r for r in scene.all_reels() if not any(r is e for e in exclude)]
        self.base2reel = [scene.reel2base(r).inverse() for r in self.reels]
        centres, radii = [], []
        for reel in self.reels:
            s = reel.spec
            centres.append(scene.reel2base(reel).act(np.array([0.0, 0.0, s.thickness / 2])))
            radii.append(float(np.hypot(s.outer_diameter / 2, s.thickness / 2)))
        self.centres = np.array(centres).reshape(-1, 3)
        self.radii = np.array(radii)

    def near(self, centre: np.ndarray, radius: float) -> np.ndarray:
        """Indices of reels whose bounding sphere comes within ``radius`` of ``centre`` (3,)."""
        if not len(self.reels):
            return np.zeros(0, dtype=int)
        d = np.linalg.norm(self.centres - centre, axis=1)
        return np.nonzero(d <= self.radii + radius)[0]


def _classify(part: int, point_reel: np.ndarray, spec: ReelSpec, tips_in_bore: bool,
              rim: int | None = None, point_tcp: np.ndarray | None = None) -> str:
    """Contact kind from the gripper part touching and where on the reel (reel frame point) it touches."""
    if part == 3:
        return "face"
    if rim is not None:  # a reel edge entered the gripper
        if rim in (2, 3):
            return "face"
        if part == 2:
            return "flush" if rim == 0 and tips_in_bore else "face"
        if rim == 1:
            return "inner_wall"
        return "annulus" if point_tcp[2] > -_SURFACE_TOL else "inner_wall"
    z = point_reel[2]
    rho = float(np.hypot(point_reel[0], point_reel[1]))
    if part == 2:
        return "flush" if z <= _SURFACE_TOL and tips_in_bore else "face"
    if z <= _SURFACE_TOL:
        return "annulus" if rho <= spec.core_outer_diameter / 2 + _SURFACE_TOL else "face"
    return "inner_wall" if rho <= spec.core_inner_diameter / 2 + _SURFACE_TOL else "face"


_PRIORITY = {"inner_wall": 0, "annulus": 1, "face": 2, "flush": 3}  # at a tie the worse kind wins


def pose_contact(obstacles: Obstacles, tcp2base: pin.SE3, gripper: GripperGeometry) -> tuple[str, Reel, np.ndarray] | None:
    """The contact of the gripper at ``tcp2base`` with any obstacle: (kind, reel, point2base), or None."""
    candidates = obstacles.near(tcp2base.translation, gripper.reach)
    if not len(candidates):
        return None
    pts, parts = gripper_samples(gripper)
    base2tcp = tcp2base.inverse()
    found = []
    for i in candidates:
        reel = obstacles.reels[i]
        tcp2reel = obstacles.base2reel[i] * tcp2base
        if gripper.in_front_of(tcp2reel):
            continue
        p_reel = pts @ tcp2reel.rotation.T + tcp2reel.translation
        hit = np.nonzero(_inside_reel(reel.spec, p_reel))[0]
        in_bore = None
        if len(hit):
            in_bore = _fingers_in_bore(reel.spec, tcp2reel, gripper)
            for j in hit[np.argsort(parts[hit])][:1]:
                found.append((_classify(int(parts[j]), p_reel[j], reel.spec, in_bore), reel,
                              tcp2base.act(pts[j])))
        rims, rim_ids = _reel_rims(reel.spec)
        reel2tcp = base2tcp * obstacles.base2reel[i].inverse()
        r_tcp = rims @ reel2tcp.rotation.T + reel2tcp.translation
        inside = gripper.contains(r_tcp)
        hit = np.nonzero(inside)[0]
        if len(hit):
            in_bore = _fingers_in_bore(reel.spec, tcp2reel, gripper) if in_bore is None else in_bore
            j = hit[0]
            found.append((_classify(int(inside[j]), rims[j], reel.spec, in_bore, int(rim_ids[j]), r_tcp[j]),
                          reel, tcp2base.act(r_tcp[j])))
    if not found:
        return None
    return min(found, key=lambda f: _PRIORITY[f[0]])


def sweep_contact(obstacles: Obstacles, pose_at: Callable[[float], pin.SE3], travel: float,
                  gripper: GripperGeometry, samples: np.ndarray | None = None) -> tuple[float, tuple[str, Reel, np.ndarray]] | None:
    """First contact along a path ``pose_at(t)``, t in [0, 1] (tcp2base); ``travel`` is the path length, m.

    ``samples`` (increasing t values from 0 to 1) gives the coarse poses to test; by default the path
    is cut so that no gripper point moves more than MAX_STEP between samples, assuming it moves at
    most ``travel`` in all. Returns (t of the last free pose, contact at the first touching pose) or None.
    The start pose is assumed free (a motion never starts in penetration; the arm stops before it).
    """
    if samples is None:
        n = max(int(np.ceil(travel / MAX_STEP)), 1)
        samples = np.linspace(0.0, 1.0, n + 1)
    lo = samples[0]
    for t in samples[1:]:
        hit = pose_contact(obstacles, pose_at(float(t)), gripper)
        if hit is None:
            lo = t
            continue
        hi = t
        tol = TOLERANCE / max(travel, 1e-9)
        while hi - lo > tol:
            mid = 0.5 * (lo + hi)
            h = pose_contact(obstacles, pose_at(mid), gripper)
            if h is None:
                lo = mid
            else:
                hi, hit = mid, h
        return float(lo), hit
    return None


def first_contact(scene: Scene, tcp2base: pin.SE3, direction: np.ndarray, max_distance: float,
                  fingers: FingerConfig | GripperGeometry, *, exclude: tuple[Reel, ...] = ()) -> Contact | None:
    """First contact of a straight TCP move from ``tcp2base`` along unit ``direction`` (3,) (base frame).

    Returns a :class:`Contact` (``distance`` travelled to the last free pose, m) or None when the
    gripper travels ``max_distance`` m freely. Reels in ``exclude`` (e.g. the one held) are ignored.
    """
    g = fingers if isinstance(fingers, GripperGeometry) else GripperGeometry.from_fingers(fingers)
    d = np.asarray(direction, dtype=float).reshape(3)
    norm = float(np.linalg.norm(d))
    if not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"direction must be a non-zero 3-vector, got {direction!r}")
    d = d / norm
    if max_distance <= 0.0:
        return None
    start = pin.SE3(tcp2base)

    def pose_at(t: float) -> pin.SE3:
        return pin.SE3(start.rotation, start.translation + d * (t * max_distance))

    out = sweep_contact(Obstacles(scene, exclude), pose_at, max_distance, g)
    if out is None:
        return None
    t, (kind, reel, point) = out
    return Contact(t * max_distance, kind, reel, point)


def _bore_stop_half_span(spec: ReelSpec, tcp2reel: pin.SE3, z_tcp: float) -> float | None:
    """Half finger span (m) along TCP x at TCP depth ``z_tcp`` where a finger meets the bore wall."""
    p = tcp2reel.act(np.array([0.0, 0.0, z_tcp]))
    if not (0.0 <= p[2] <= spec.thickness):
        return None
    u = tcp2reel.rotation[:, 0]
    a = u[0] ** 2 + u[1] ** 2
    b = 2.0 * (p[0] * u[0] + p[1] * u[1])
    c = p[0] ** 2 + p[1] ** 2 - (spec.core_inner_diameter / 2) ** 2
    if c >= 0.0 or a < 1e-12:
        return None  # this finger section is not inside the bore
    root = np.sqrt(b * b - 4.0 * a * c)
    t_plus, t_minus = (-b + root) / (2.0 * a), (-b - root) / (2.0 * a)
    return float(min(t_plus, -t_minus))


def inside_grip_stop_width(scene: Scene, tcp2base: pin.SE3, fingers: FingerConfig | GripperGeometry,
                           *, exclude: tuple[Reel, ...] = ()) -> float | None:
    """Finger span (m, outer faces) at which fingers opening along TCP x meet a bore wall, or None.

    The two fingers open symmetrically about the TCP axis along the TCP x axis; their outer faces
    span the finger length (tips back to the stop face). The span is twice the smallest distance
    from the axis to a bore wall along +-x over the sections of that length that lie inside a bore
    (≈ ``core_inner_diameter`` when centred, less with an offset; several reels when the fingers
    are longer than a thin reel). None when no finger section is inside a core.
    """
    g = fingers if isinstance(fingers, GripperGeometry) else GripperGeometry.from_fingers(fingers)
    obstacles = Obstacles(scene, exclude)
    spans = []
    for i in obstacles.near(tcp2base.translation, g.reach):
        reel = obstacles.reels[i]
        tcp2reel = obstacles.base2reel[i] * tcp2base
        for z in np.linspace(0.0, -g.length, 31):
            if _axis_in_bore(reel.spec, tcp2reel, float(z)):
                half = _bore_stop_half_span(reel.spec, tcp2reel, float(z))
                if half is not None:
                    spans.append(2.0 * half)
    return min(spans) if spans else None


def reel_holding_fingers(scene: Scene, tcp2base: pin.SE3, fingers: FingerConfig | GripperGeometry,
                         *, exclude: tuple[Reel, ...] = ()) -> Reel | None:
    """The reel whose bore holds the fingers just in front of the stop face (the one a grip lifts), or None."""
    g = fingers if isinstance(fingers, GripperGeometry) else GripperGeometry.from_fingers(fingers)
    for reel in scene.all_reels():
        if any(reel is e for e in exclude):
            continue
        if _fingers_in_bore(reel.spec, scene.reel2base(reel).inverse() * tcp2base, g):
            return reel
    return None
