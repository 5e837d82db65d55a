"""People of the five classes as articulated triangle meshes, for the depth renderer.

Every body is a set of rigid parts made once from open3d primitives
(``TriangleMesh.create_cylinder`` / ``create_sphere`` / ``create_box`` /
``create_torus``), cached per (class, variant, height). A frame only computes one
rigid transform per part with numpy and applies it to the cached vertex array, so
:func:`person_mesh` costs well under a millisecond.

Frames. The *assembly frame* of a person has x forward (the heading), y left, z up,
floor at z = 0. It is shifted so that its origin is the centre of the assembly's
footprint (the x-y bounding box of all its vertices in the neutral pose: standing
still, gait phase 0): that point is ``PersonState.(x, y)``. For push_wheelchair the
assembly is chair + passenger + pusher, so (x, y) lies between chair and pusher,
about at the chair's rear wheels. World = Rz(heading) * assembly + (x, y, 0).

Each part is placed by an origin o, an axis direction a (the part's local +z) and a
hint h: R = [x y z] with z = a/|a|, x = (h - (h.z) z)/|.|, y = z cross x.

Body (anthropometric ratios of Drillis and Contini, H = ``height_m``): hip joints at
0.53 H, knee 0.285 H, ankle 0.039 H, shoulder joints 0.818 H, head top H; thigh and
shin 0.245 H, upper arm 0.186 H, forearm 0.146 H, hand 0.108 H, foot 0.152 H.
Parts: head (ellipsoid), neck, torso (tapered elliptic cylinder), upper arms,
forearms, hands (boxes), thighs, shins (tapered cylinders), feet (boxes).
``PersonState.variant`` draws, deterministically, shoulder width, girth, limb
thickness, head size (each +-10 %), leg/torso proportion (+-3 %), arm pose
(abduction 3-9 deg, elbow 5-25 deg, shoulder flexion -4..8 deg), lean and stride.

Gait (walking classes), w = 2 pi gait_phase, amplitude g = min(1, speed / 1 m/s)^0.5:
hip flexion +-22 deg g sin w (legs in antiphase), knee flexion 4 deg + 55 deg g
max(0, cos w)^2 during swing, arm swing +-18 deg g opposite to the legs; the body is
lowered so the lower foot touches the floor. Standing still (speed 0) is g = 0.

Classes:

- pedestrian: standing/walking person, lean -2..5 deg.
- walker: a walking frame (four legs r = 12 mm, two side rails, side braces at 0.25
  and a front bar at 0.7 of its height, grips; 0.52-0.58 m wide, 0.5 m deep,
  0.485 H +- 4 % tall, i.e. 0.85 m for H = 1.75) 0.2 m in front of a person leaning
  forward 8-16 deg, hands on the grips (two-link arm IK), short steps (g x 0.6).
- crutches: person with two forearm crutches (shaft diameter 22 mm, handle, cuff
  piece along the forearm), shafts from the hands slanted 12-18 deg from vertical
  to tips on the floor, 25-40 deg outward from straight ahead; arms flexed forward
  14 deg, elbows 20 deg; the crutches swing with the arms (g x 0.8).
- wheelchair: seated person (thighs horizontal, shins vertical, feet on footrests)
  on a chair: seat at 0.47-0.51 m, backrest, push handles, armrests, frame tubes,
  two large wheels (diameter 0.58-0.62 m; tyre torus tube r = 17 mm, push rim,
  hub, six spokes r = 6 mm), two casters (diameter 0.13 m) with forks. Hands on
  the push rims, stroking with the gait phase while moving. The wheels turn with
  ``gait_phase`` (= distance / (0.6 H), see :mod:`robotapp.world.motion`): by
  k x 60 deg per phase cycle, k the whole number of spoke periods nearest to the
  true rolling angle 0.6 H / R, so the spokes never jump when the phase wraps.
- push_wheelchair: a wheelchair with a seated passenger (height 0.92-1.02 x
  ``height_m``, hands on lap or armrests) and a standing pusher of ``height_m``
  behind it, hands on the push handles, walking with g x 0.7.

Seated height follows from H: head top = seat + 0.085 + 0.47 H (about 1.40 m at
H = 1.75 m, 0.80 of standing height).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import open3d as o3d

from robotapp.common.classes import PERSON_CLASSES
from robotapp.world.spec import PersonState

_DEG = math.pi / 180.0
_EY = np.array([0.0, 1.0, 0.0])
_EZ = np.array([0.0, 0.0, 1.0])
_FWD = np.array([1.0, 0.0, 0.0])

Mesh = tuple[np.ndarray, np.ndarray]


# -- primitives (part-local frames) --------------------------------------------------


def _mesh(m: o3d.geometry.TriangleMesh) -> Mesh:
    return np.asarray(m.vertices, dtype=np.float64).copy(), np.asarray(m.triangles, np.int64)


def _tube(rx: float, ry: float, length: float, taper: float = 1.0, res: int = 12) -> Mesh:
    """Elliptic cylinder along +z from 0 to ``length``, radii (rx, ry) at z = 0 and
    ``taper`` times those at z = length."""
    v, t = _mesh(o3d.geometry.TriangleMesh.create_cylinder(1.0, length, res, 1))
    top = v[:, 2] > 0
    v[:, 0] *= rx
    v[:, 1] *= ry
    v[top, :2] *= taper
    v[:, 2] += length / 2
    return v, t


def _ellipsoid(a: float, b: float, c: float, res: int = 10) -> Mesh:
    v, t = _mesh(o3d.geometry.TriangleMesh.create_sphere(1.0, res))
    return v * np.array([a, b, c]), t


def _block(dx: float, dy: float, dz: float) -> Mesh:
    """Box of extents (dx, dy, dz), centred in x and y, z from 0 to dz."""
    v, t = _mesh(o3d.geometry.TriangleMesh.create_box(dx, dy, dz))
    return v - np.array([dx / 2, dy / 2, 0.0]), t


def _ring(radius: float, tube: float, radial: int = 36, tubular: int = 8) -> Mesh:
    """Torus around the local z axis."""
    return _mesh(o3d.geometry.TriangleMesh.create_torus(radius, tube, radial, tubular))


def _frames(axis: np.ndarray, hint: np.ndarray) -> np.ndarray:
    """(P, 3, 3) rotations whose columns are x, y, z (module docstring)."""
    z = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    x = hint - np.sum(hint * z, axis=-1, keepdims=True) * z
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    bad = n[:, 0] < 1e-6
    if bad.any():  # hint parallel to the axis: any perpendicular will do
        e = np.where(np.abs(z[bad, :1]) < 0.9, _FWD, _EY)
        x[bad] = e - np.sum(e * z[bad], axis=-1, keepdims=True) * z[bad]
        n[bad] = np.linalg.norm(x[bad], axis=-1, keepdims=True)
    x = x / n
    y = np.stack(
        [
            z[:, 1] * x[:, 2] - z[:, 2] * x[:, 1],
            z[:, 2] * x[:, 0] - z[:, 0] * x[:, 2],
            z[:, 0] * x[:, 1] - z[:, 1] * x[:, 0],
        ],
        axis=-1,
    )  # z cross x (np.cross is slow on small arrays)
    return np.stack([x, y, z], axis=-1)


def _placed(mesh: Mesh, origin: np.ndarray, axis: np.ndarray, hint: np.ndarray = _FWD) -> Mesh:
    r = _frames(np.asarray(axis, float)[None], np.asarray(hint, float)[None])[0]
    return mesh[0] @ r.T + np.asarray(origin, float), mesh[1]


def _rod(p0: np.ndarray, p1: np.ndarray, r: float, res: int = 8) -> Mesh:
    """A fixed tube between two points (frame tubes)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    return _placed(_tube(r, r, float(np.linalg.norm(p1 - p0)), res=res), p0, p1 - p0)


# -- rig: parts, pose buffer ----------------------------------------------------------


class _Pose:
    """Per-part origin / axis / hint in the assembly frame; identity by default."""

    def __init__(self, names: dict[str, int]) -> None:
        n = len(names)
        self.names = names
        self.origin = np.zeros((n, 3))
        self.axis = np.tile(_EZ, (n, 1))
        self.hint = np.tile(_FWD, (n, 1))

        self.zscale = np.ones(n)

    def set(
        self, name: str, origin: np.ndarray, axis: np.ndarray, hint: np.ndarray, zscale: float = 1.0
    ) -> None:
        i = self.names[name]
        self.origin[i] = origin
        self.axis[i] = axis
        self.hint[i] = hint
        self.zscale[i] = zscale


PoseFn = Callable[[_Pose, float, float], None]


class _Builder:
    def __init__(self) -> None:
        self.verts: list[np.ndarray] = []
        self.tris: list[np.ndarray] = []
        self.names: dict[str, int] = {}

    def add(self, name: str, mesh: Mesh) -> None:
        """A part posed every frame (its mesh in its local frame)."""
        offset = sum(len(v) for v in self.verts)
        self.names[name] = len(self.names)
        self.verts.append(mesh[0])
        self.tris.append(mesh[1] + offset)

    def add_fixed(self, meshes: list[Mesh]) -> None:
        """Parts rigid in the assembly frame (meshes already placed), as one part."""
        offset = 0
        vs, ts = [], []
        for v, t in meshes:
            vs.append(v)
            ts.append(t + offset)
            offset += len(v)
        self.add(f"fixed{len(self.names)}", (np.concatenate(vs), np.concatenate(ts)))


@dataclass(frozen=True)
class _Rig:
    verts: np.ndarray  # (V, 3) part-local
    tris: np.ndarray  # (T, 3) uint32, read-only
    part: np.ndarray  # (V,) part index of each vertex
    names: dict[str, int]
    pose: PoseFn
    centre: np.ndarray  # (3,) footprint centre (z = 0) in the assembly frame

    def assembly_vertices(self, phase: float, speed: float) -> np.ndarray:
        buf = _Pose(self.names)
        self.pose(buf, phase, speed)
        r = _frames(buf.axis, buf.hint)
        r[:, :, 2] *= buf.zscale[:, None]  # stretch along the part's axis (crutch shafts)
        rv = r[self.part]
        return np.einsum("vij,vj->vi", rv, self.verts) + buf.origin[self.part]


def _finish(b: _Builder, pose: PoseFn) -> _Rig:
    verts = np.concatenate(b.verts)
    part = np.concatenate([np.full(len(v), i) for i, v in enumerate(b.verts)])
    tris = np.concatenate(b.tris).astype(np.uint32)
    tris.setflags(write=False)
    rig = _Rig(verts, tris, part, b.names, pose, np.zeros(3))
    neutral = rig.assembly_vertices(0.0, 0.0)
    lo, hi = neutral.min(axis=0), neutral.max(axis=0)
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])
    return _Rig(verts, tris, part, b.names, pose, centre)


# -- the human body -------------------------------------------------------------------


@dataclass(frozen=True)
class _Body:
    """Dimensions (m) and rest pose (rad) of one person."""

    height: float
    hip_half: float
    shoulder_half: float
    hip_z: float  # hip joint height standing
    thigh: float
    shin: float
    ankle_h: float
    foot_len: float
    foot_h: float
    trunk: float  # hip centre to shoulder line
    upper_arm: float
    forearm: float
    hand: float
    neck: float
    head: tuple[float, float, float]  # semi-axes x, y, z
    girth_x: float  # torso semi-axes at the hips
    girth_y: float
    limb: float  # limb radius scale
    abduction: float
    elbow: float
    shoulder_flex: float
    lean: float
    stride: float

    @property
    def grip(self) -> float:
        """Elbow to the middle of the palm."""
        return self.forearm + 0.45 * self.hand


def _draw_body(height: float, rng: np.random.Generator, lean: tuple[float, float]) -> _Body:
    def u(lo: float = 0.9, hi: float = 1.1) -> float:
        return float(rng.uniform(lo, hi))

    h = height
    s = h / 1.75
    legs = u(0.97, 1.03)
    shoulder, girth, limb, head = u(), u(), u(), u(0.93, 1.07)
    return _Body(
        height=h,
        hip_half=0.09 * s * girth,
        shoulder_half=0.18 * s * shoulder,
        hip_z=0.53 * h * legs,
        thigh=0.245 * h * legs,
        shin=0.246 * h * legs,
        ankle_h=0.039 * h,
        foot_len=0.152 * h,
        foot_h=0.07 * s,
        trunk=(0.818 - 0.53 * legs) * h,
        upper_arm=0.186 * h,
        forearm=0.146 * h,
        hand=0.108 * h * 0.9,
        neck=0.085 * s,
        head=(0.095 * s * head, 0.078 * s * head, 0.115 * s * head),
        girth_x=0.11 * s * girth,
        girth_y=0.165 * s * girth,
        limb=s * limb,
        abduction=u(3, 9) * _DEG,
        elbow=u(5, 25) * _DEG,
        shoulder_flex=u(-4, 8) * _DEG,
        lean=u(*lean) * _DEG,
        stride=u(0.85, 1.1),
    )


def _add_body(b: _Builder, d: _Body, p: str) -> None:
    k = d.limb
    b.add(p + "torso", _tube(d.girth_x, d.girth_y, d.trunk + 0.12 * d.limb, 1.08, res=16))
    b.add(p + "neck", _tube(0.055 * k, 0.055 * k, d.neck + 0.04))
    b.add(p + "head", _ellipsoid(*d.head))
    for side in "lr":
        b.add(p + "uarm" + side, _tube(0.045 * k, 0.045 * k, d.upper_arm, 0.82))
        b.add(p + "farm" + side, _tube(0.037 * k, 0.037 * k, d.forearm, 0.78))
        b.add(p + "hand" + side, _block(0.085 * k, 0.03 * k, d.hand))
        b.add(p + "thigh" + side, _tube(0.075 * k, 0.075 * k, d.thigh, 0.68))
        b.add(p + "shin" + side, _tube(0.05 * k, 0.05 * k, d.shin, 0.68))
        b.add(p + "foot" + side, _block(d.foot_h, 0.095 * k, d.foot_len))


def _foot(d: _Body, ankle: np.ndarray, beta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Foot perpendicular to a shin tilted ``beta`` forward: origin (heel), axis, hint."""
    f = np.array([math.cos(beta), 0.0, math.sin(beta)])
    down = np.array([math.sin(beta), 0.0, -math.cos(beta)])
    origin = ankle + (d.ankle_h - d.foot_h / 2) * down - 0.25 * d.foot_len * f
    return origin, f, -down


def _legs(d: _Body, hip_c: np.ndarray, angles: list[tuple[float, float, float]]) -> list:
    """Leg points for (hip flexion, knee flexion, shin-vs-foot extra) per side (l, r)."""
    out = []
    for side, (a, kf, _) in zip((1.0, -1.0), angles, strict=True):
        hip = hip_c + np.array([0.0, side * d.hip_half, 0.0])
        knee = hip + d.thigh * np.array([math.sin(a), 0.0, -math.cos(a)])
        beta = a - kf
        ankle = knee + d.shin * np.array([math.sin(beta), 0.0, -math.cos(beta)])
        out.append((hip, knee, ankle, beta))
    return out


def _sole_z(d: _Body, ankle: np.ndarray, beta: float) -> float:
    o, f, n = _foot(d, ankle, beta)
    heel = o - d.foot_h / 2 * n
    return float(min(heel[2], (heel + d.foot_len * f)[2]))


def _set_leg(buf: _Pose, d: _Body, p: str, side: str, leg: tuple) -> None:
    hip, knee, ankle, beta = leg
    buf.set(p + "thigh" + side, hip, knee - hip, _FWD)
    buf.set(p + "shin" + side, knee, ankle - knee, _FWD)
    buf.set(p + "foot" + side, *_foot(d, ankle, beta))


def _walking_legs(d: _Body, phase: float, g: float) -> tuple[list, float]:
    """Legs at the hip centre (0, 0, 0) and the height that puts the lower foot on the floor."""
    w = 2 * math.pi * phase
    amp = g * d.stride
    hip = 22 * _DEG * amp * math.sin(w)
    swing_l = max(0.0, math.cos(w)) ** 2
    swing_r = max(0.0, -math.cos(w)) ** 2
    angles = [
        (hip, (4 + 55 * amp * swing_l) * _DEG, 0.0),
        (-hip, (4 + 55 * amp * swing_r) * _DEG, 0.0),
    ]
    legs = _legs(d, np.zeros(3), angles)
    z0 = -min(_sole_z(d, leg[2], leg[3]) for leg in legs)
    return angles, z0


def _two_link(
    s: np.ndarray, target: np.ndarray, a: float, b: float, pole: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Elbow position and forearm direction reaching from shoulder ``s`` to ``target``
    with upper arm ``a`` and forearm ``b``, the elbow bent towards ``pole``."""
    v = target - s
    dist = float(np.linalg.norm(v))
    e = v / dist
    dc = min(max(dist, abs(a - b) + 1e-3), a + b - 1e-4)
    cos_a = (a * a + dc * dc - b * b) / (2 * a * dc)
    p = pole - float(pole @ e) * e
    p /= np.linalg.norm(p)
    elbow = s + a * (cos_a * e + math.sqrt(max(0.0, 1 - cos_a * cos_a)) * p)
    f = target - elbow
    return elbow, f / np.linalg.norm(f)


def _set_upper(
    buf: _Pose,
    d: _Body,
    p: str,
    hip_c: np.ndarray,
    lean: float,
    arms: Callable[[np.ndarray, float], tuple[np.ndarray, np.ndarray]],
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Torso, neck, head and arms above hip centre ``hip_c``; ``arms(shoulder, side)``
    gives (elbow, forearm direction). Returns elbow and grip point per side."""
    up = np.array([math.sin(lean), 0.0, math.cos(lean)])
    buf.set(p + "torso", hip_c - 0.08 * d.limb * up, up, _FWD)
    sc = hip_c + d.trunk * up
    buf.set(p + "neck", sc, up, _FWD)
    buf.set(p + "head", sc + (d.neck + 0.9 * d.head[2]) * up, up, _FWD)
    out = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        shoulder = sc + np.array([0.0, sign * d.shoulder_half, 0.0])
        elbow, f = arms(shoulder, sign)
        buf.set(p + "uarm" + side, shoulder, elbow - shoulder, _FWD)
        buf.set(p + "farm" + side, elbow, f, _FWD)
        wrist = elbow + d.forearm * f
        buf.set(p + "hand" + side, wrist, f, np.array([f[2], 0.0, -f[0]]))  # ey cross f
        out[side] = (elbow, wrist + 0.45 * d.hand * f)
    return out


def _free_arms(d: _Body, swing: float, flex: float = 0.0, elbow: float = 0.0) -> Callable:
    """Hanging arms: shoulder flexion (rest + ``flex`` +- ``swing`` for left/right)."""

    def arms(shoulder: np.ndarray, sign: float) -> tuple[np.ndarray, np.ndarray]:
        a = d.shoulder_flex + flex - sign * swing
        ab = d.abduction
        e = d.elbow + elbow + max(0.0, a) * 0.5
        d1 = np.array(
            [math.sin(a) * math.cos(ab), sign * math.sin(ab), -math.cos(a) * math.cos(ab)]
        )
        d2 = np.array(
            [math.sin(a + e) * math.cos(ab), sign * math.sin(ab), -math.cos(a + e) * math.cos(ab)]
        )
        return shoulder + d.upper_arm * d1, d2 / np.linalg.norm(d2)

    return arms


def _ik_arms(d: _Body, grips: Callable[[float], np.ndarray], pole: np.ndarray) -> Callable:
    def arms(shoulder: np.ndarray, sign: float) -> tuple[np.ndarray, np.ndarray]:
        return _two_link(shoulder, grips(sign), d.upper_arm, d.grip, pole * [1.0, sign, 1.0])

    return arms


def _pose_walking(
    buf: _Pose,
    d: _Body,
    p: str,
    x: float,
    phase: float,
    g: float,
    arms: Callable | None = None,
) -> dict:
    """A standing/walking body with its pelvis above (x, 0)."""
    angles, z0 = _walking_legs(d, phase, g)
    hip_c = np.array([x, 0.0, z0])
    for side, leg in zip("lr", _legs(d, hip_c, angles), strict=True):
        _set_leg(buf, d, p, side, leg)
    if arms is None:
        swing = 18 * _DEG * g * d.stride * math.sin(2 * math.pi * phase)
        arms = _free_arms(d, swing)
    return _set_upper(buf, d, p, hip_c, d.lean, arms)


def _gait(speed: float) -> float:
    return min(1.0, max(0.0, speed) / 1.0) ** 0.5


# -- classes --------------------------------------------------------------------------


def _pedestrian(rng: np.random.Generator, height: float) -> _Rig:
    d = _draw_body(height, rng, (-2, 5))
    b = _Builder()
    _add_body(b, d, "")

    def pose(buf: _Pose, phase: float, speed: float) -> None:
        _pose_walking(buf, d, "", 0.0, phase, _gait(speed))

    return _finish(b, pose)


def _walker(rng: np.random.Generator, height: float) -> _Rig:
    d = _draw_body(height, rng, (8, 16))
    width = float(rng.uniform(0.52, 0.58))
    tall = 0.485 * height * float(rng.uniform(0.96, 1.04))
    depth = 0.5
    x0 = d.trunk * math.sin(d.lean) + 0.2  # rear legs, in front of the feet
    b = _Builder()
    _add_body(b, d, "")
    r = 0.012
    fixed = []
    for y in (width / 2, -width / 2):
        for x in (x0, x0 + depth):
            fixed.append(_rod([x, y, 0.0], [x, y, tall], r))
        fixed.append(_rod([x0 - 0.02, y, tall], [x0 + depth, y, tall], r))  # side rail
        fixed.append(_rod([x0, y, 0.25 * tall], [x0 + depth, y, 0.25 * tall], r))  # brace
        fixed.append(_rod([x0 - 0.02, y, tall + 0.005], [x0 + 0.13, y, tall + 0.005], 0.02))
    fixed.append(_rod([x0 + depth, -width / 2, 0.7 * tall], [x0 + depth, width / 2, 0.7 * tall], r))
    b.add_fixed(fixed)
    grip_x = x0 + 0.06

    def grips(sign: float) -> np.ndarray:
        return np.array([grip_x, sign * (width / 2 - 0.01), tall + 0.03])

    arms = _ik_arms(d, grips, np.array([-0.3, 0.7, -1.0]))

    def pose(buf: _Pose, phase: float, speed: float) -> None:
        _pose_walking(buf, d, "", 0.0, phase, 0.6 * _gait(speed), arms)

    return _finish(b, pose)


def _crutches(rng: np.random.Generator, height: float) -> _Rig:
    d = _draw_body(height, rng, (3, 8))
    slant = float(rng.uniform(12, 18)) * _DEG
    outward = float(rng.uniform(25, 40)) * _DEG  # azimuth of the tip from straight ahead
    b = _Builder()
    _add_body(b, d, "")
    for side in "lr":
        b.add("shaft" + side, _tube(0.011, 0.011, 1.0, res=8))  # unit length, stretched
        b.add("cuff" + side, _tube(0.01, 0.01, 0.2, res=8))
        b.add("handle" + side, _tube(0.013, 0.013, 0.12, res=8))
    flex, elbow = 14 * _DEG, 20 * _DEG
    # Tip offset from the grip, from the rest pose: grip height x tan(slant).
    probe = _Pose(b.names)
    grip_z = _pose_walking(probe, d, "", 0.0, 0.0, 0.0, _free_arms(d, 0.0, flex, elbow))["l"][1][2]
    reach = grip_z * math.tan(slant)

    def pose(buf: _Pose, phase: float, speed: float) -> None:
        g = 0.8 * _gait(speed)
        swing = 12 * _DEG * g * math.sin(2 * math.pi * phase)
        hands = _pose_walking(buf, d, "", 0.0, phase, g, _free_arms(d, swing, flex, elbow))
        for side, sign in (("l", 1.0), ("r", -1.0)):
            elbow_p, grip = hands[side]
            tip = np.array(
                [grip[0] + reach * math.cos(outward), grip[1] + sign * reach * math.sin(outward), 0]
            )
            shaft = tip - grip
            buf.set("shaft" + side, grip, shaft, _FWD, float(np.linalg.norm(shaft)))
            buf.set("cuff" + side, grip, elbow_p - grip, _FWD)
            buf.set("handle" + side, grip - [0.04, 0.0, 0.0], _FWD, _EZ)

    return _finish(b, pose)


@dataclass(frozen=True)
class _Chair:
    seat_z: float
    half_width: float
    wheel_r: float
    wheel_x: float
    wheel_y: float
    rim_y: float
    handle: tuple[float, float, float]  # grip point (y > 0 side)
    armrest_z: float
    hip: np.ndarray  # passenger hip centre
    spoke_steps: int  # spoke periods (60 deg) per gait cycle


def _add_chair(b: _Builder, rng: np.random.Generator, d: _Body, pusher_h: float) -> _Chair:
    seat_z = float(rng.uniform(0.47, 0.51))
    hw = float(rng.uniform(0.21, 0.24))
    wheel_r = float(rng.uniform(0.29, 0.31))
    wheel_x, wheel_y = -0.12, hw + 0.06
    rim_y = wheel_y + 0.035
    hip = np.array([-0.10, 0.0, seat_z + 0.085])
    back_x = -0.10 - d.girth_x - 0.03
    top_z = seat_z + 0.46
    handle = (back_x - 0.13, hw + 0.01, top_z + 0.02)
    armrest_z = seat_z + 0.22
    foot_z = hip[2] + d.thigh * math.sin(2 * _DEG) - d.shin - d.ankle_h  # under the soles
    t = 0.012
    fixed = [
        _placed(_block(0.44, 2 * hw, 0.06), [0.0, 0.0, seat_z - 0.06], _EZ),  # seat
        _placed(_block(0.03, 2 * hw, 0.42), [back_x + 0.015, 0.0, seat_z], _EZ),  # backrest
    ]
    for sign in (1.0, -1.0):
        y = sign * (hw + 0.01)
        fixed += [
            _rod([back_x, y, 0.28], [back_x, y, top_z], t),  # back post
            _rod([back_x, y, top_z], [handle[0], y, handle[2]], t),  # handle tube
            _rod([handle[0] + 0.1, y, handle[2]], [handle[0] - 0.02, y, handle[2]], 0.017),
            _rod([back_x, y, seat_z - 0.04], [0.24, y, seat_z - 0.04], t),  # seat rail
            _rod([back_x, y, 0.28], [0.20, y, 0.28], t),  # lower rail
            _rod([0.22, y, seat_z - 0.04], [0.36, sign * 0.15, foot_z], t),  # front tube
            _placed(_block(0.15, 0.13, 0.02), [0.40, sign * 0.1, foot_z - 0.02], _EZ),  # footrest
            _placed(_block(0.34, 0.05, 0.03), [-0.03, sign * (hw + 0.02), armrest_z], _EZ),
            _rod([0.12, y, seat_z - 0.04], [0.12, y, armrest_z], t),  # armrest post
            _rod([0.30, sign * 0.19, 0.065], [0.30, sign * 0.19, seat_z - 0.04], t),  # fork
            _placed(_ring(0.045, 0.02, 12, 5), [0.30, sign * 0.19, 0.065], _EY),  # caster
            _placed(
                _tube(0.03, 0.03, 0.07), [wheel_x, sign * wheel_y - 0.035, wheel_r], _EY
            ),  # hub
        ]
    b.add_fixed(fixed)
    for side in "lr":
        b.add("tyre" + side, _ring(wheel_r - 0.017, 0.017, 36, 6))
        b.add("rim" + side, _ring(wheel_r - 0.04, 0.009, 28, 4))
        spokes = [
            _placed(
                _tube(0.006, 0.006, wheel_r - 0.05, res=6), [0, 0, 0], [math.cos(a), math.sin(a), 0]
            )
            for a in np.arange(6) * (math.pi / 3)
        ]
        vs = [s[0] for s in spokes]
        offs = np.cumsum([0] + [len(v) for v in vs[:-1]])
        b.add(
            "spokes" + side,
            (
                np.concatenate(vs),
                np.concatenate([s[1] + o for s, o in zip(spokes, offs, strict=True)]),
            ),
        )
    roll = 0.6 * pusher_h / wheel_r  # true wheel angle per gait cycle
    steps = max(1, round(roll / (math.pi / 3)))
    return _Chair(seat_z, hw, wheel_r, wheel_x, wheel_y, rim_y, handle, armrest_z, hip, steps)


def _pose_chair(buf: _Pose, c: _Chair, phase: float) -> None:
    angle = phase * c.spoke_steps * math.pi / 3
    hint = np.array([math.cos(angle), 0.0, -math.sin(angle)])
    for side, sign in (("l", 1.0), ("r", -1.0)):
        centre = np.array([c.wheel_x, sign * c.wheel_y, c.wheel_r])
        buf.set("tyre" + side, centre, _EY, hint)
        buf.set("spokes" + side, centre, _EY, hint)
        buf.set("rim" + side, centre + np.array([0.0, sign * 0.035, 0.0]), _EY, hint)


def _pose_seated(buf: _Pose, d: _Body, p: str, hip_c: np.ndarray, arms: Callable) -> None:
    angles = [(92 * _DEG, 92 * _DEG, 0.0), (92 * _DEG, 92 * _DEG, 0.0)]
    for side, leg in zip("lr", _legs(d, hip_c, angles), strict=True):
        hip, knee, ankle, _ = leg
        _set_leg(buf, d, p, side, (hip, knee, ankle, 0.0))
    _set_upper(buf, d, p, hip_c, d.lean, arms)


def _wheelchair(rng: np.random.Generator, height: float) -> _Rig:
    d = _draw_body(height, rng, (-6, 4))
    b = _Builder()
    _add_body(b, d, "")
    c = _add_chair(b, rng, d, height)

    def pose(buf: _Pose, phase: float, speed: float) -> None:
        g = _gait(speed)
        _pose_chair(buf, c, phase)
        psi = (5 + 35 * g * math.sin(2 * math.pi * phase)) * _DEG  # hand on the rim, from the top

        def grips(sign: float) -> np.ndarray:
            r = c.wheel_r - 0.04
            return np.array(
                [
                    c.wheel_x + r * math.sin(psi),
                    sign * (c.rim_y + 0.01),
                    c.wheel_r + r * math.cos(psi),
                ]
            )

        _pose_seated(buf, d, "", c.hip, _ik_arms(d, grips, np.array([-1.0, 0.4, -0.3])))

    return _finish(b, pose)


def _push_wheelchair(rng: np.random.Generator, height: float) -> _Rig:
    pusher = _draw_body(height, rng, (5, 12))
    rider = _draw_body(height * float(rng.uniform(0.92, 1.02)), rng, (-6, 4))
    on_lap = bool(rng.uniform() < 0.5)
    b = _Builder()
    _add_body(b, rider, "p.")
    _add_body(b, pusher, "")
    c = _add_chair(b, rng, rider, height)
    hx, hy, hz = c.handle
    reach = 0.38 + pusher.trunk * math.sin(pusher.lean)
    px = hx - reach

    def handles(sign: float) -> np.ndarray:
        return np.array([hx, sign * hy, hz + 0.01])

    def lap(sign: float) -> np.ndarray:
        if on_lap:
            return c.hip + np.array([0.25, sign * 0.08, 0.1])
        return np.array([0.02, sign * (c.half_width + 0.02), c.armrest_z + 0.05])

    push_arms = _ik_arms(pusher, handles, np.array([-0.4, 0.6, -1.0]))
    rider_arms = _ik_arms(rider, lap, np.array([-1.0, 0.5, -0.5]))

    def pose(buf: _Pose, phase: float, speed: float) -> None:
        _pose_chair(buf, c, phase)
        _pose_seated(buf, rider, "p.", c.hip, rider_arms)
        _pose_walking(buf, pusher, "", px, phase, 0.7 * _gait(speed), push_arms)

    return _finish(b, pose)


_CLASSES: dict[str, Callable[[np.random.Generator, float], _Rig]] = {
    "pedestrian": _pedestrian,
    "wheelchair": _wheelchair,
    "push_wheelchair": _push_wheelchair,
    "crutches": _crutches,
    "walker": _walker,
}
assert set(_CLASSES) == set(PERSON_CLASSES)


@lru_cache(maxsize=256)
def _rig(cls: str, variant: int, height_mm: int) -> _Rig:
    if cls not in _CLASSES:
        raise ValueError(f"unknown person class {cls!r}; expected one of {PERSON_CLASSES}")
    rng = np.random.default_rng([variant % 2**64, PERSON_CLASSES.index(cls), 0xB0D1E5])
    return _CLASSES[cls](rng, height_mm / 1000.0)


def person_mesh(state: PersonState) -> tuple[np.ndarray, np.ndarray]:
    """The person's triangle mesh in the world frame at this instant.

    Returns (vertices (V, 3) float32, world frame, m; triangles (T, 3) uint32). The
    triangle array is shared between calls (read-only); V and T depend only on the
    class. World = Rz(heading) (assembly - footprint centre) + (x, y, 0).
    """
    rig = _rig(state.cls, int(state.variant), round(state.height_m * 1000))
    local = rig.assembly_vertices(state.gait_phase, state.speed) - rig.centre
    c, s = math.cos(state.heading), math.sin(state.heading)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    world = local @ rot.T + np.array([state.x, state.y, 0.0])
    return world.astype(np.float32), rig.tris
