"""One frame of the operator view, drawn with OpenCV: ``draw_view(view, ...) -> RGB image``.

Layout (:class:`ViewStyle`, :func:`view_layout`; all sizes in output pixels)::

    +---------------------------------------------------------------+
    | header: t, frame seq, guidance state, counts, the decision    |
    |         the last spoken line                                  |
    +--------------------------------+------------------------------+
    | depth panel: the jet image     | map panel: top-down, world   |
    | (fitted, aspect kept), ROIs,   | (odometry) frame, centred on |
    | detections, tracks with class  | the robot, +x up, +y left    |
    | bars                           |                              |
    +--------------------------------+------------------------------+

Depth panel: the depth in the project's jet encoding over a fixed range
(:func:`robotapp.perception.detection.encoding.jet_encode`, ``"fixed"``, ``depth_range_m``: the
same depth has the same colour in every frame) scaled by s = min(panel width / w,
panel height / h) (nearest neighbour up, area down), centred horizontally under the
header. A depth-image point (u, v) is drawn at (x0 + s u, y0 + s v)
(:func:`depth_point_to_view`, :func:`depth_box_to_view`). On it: the proposals (the
ROIs the detector scored) as thin lines blended at ``proposal_alpha``; each detection
as a 1 px box in its class colour with its score under it; each track as a box
(``TrackedPerson.box``; 2 px when matched this frame, 1 px when predicted) in the colour
of its most likely class on a black outline, ``#id class probability`` above it and a
bar chart of its class probabilities (``CLASS_CODES`` under the bars) beside it.

Map panel (the choice: centred on the robot, axes of the odometry frame fixed, so the
routes keep their shape and the robot's heading turns): a world point (x, y) is drawn
at (cx - (y - y_r) k, cy - (x - x_r) k) (:func:`world_to_map`), (cx, cy) the panel's
centre, (x_r, y_r) the robot's odometry position, k = min(panel size) /
``map_extent_m`` pixels per metre. On it: a ``grid_m`` grid (the odometry axes
brighter), the camera's horizontal field of view, the area of interest (the wedge of
radius ``area_distance_m`` and half angle ``area_half_angle_deg`` about the heading),
the stairs and elevator routes from the home pose (the decided goal's thick and
yellow), goals and home with their headings, the detections' floor positions (x), the
robot (footprint circle and heading), and each track: a dot in its class colour
(filled: matched this frame; a ring: predicted), its id, the velocity arrow (the way
covered in ``velocity_arrow_s``) and the 2-sigma position ellipse: with
position_cov = V diag(l1, l2) V^T, the points p + 2 (sqrt(l1) cos a v1 + sqrt(l2)
sin a v2).

Text goes through OpenCV's Hershey fonts, which have ASCII only: other letters are
written without their accents (NFKD), the rest as "?".
"""

from __future__ import annotations

import math
import unicodedata
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robotapp.behaviors.guidance import GuidanceConfig
from robotapp.behaviors.navigation import NavigationConfig
from robotapp.common.classes import CLASSES
from robotapp.perception.detection.encoding import JET_LUT, jet_encode
from robotapp.perception.types import TrackedPerson
from robotapp.view.errors import MissingExtraError
from robotapp.view.frame import ViewFrame

try:
    import cv2
except ImportError as exc:  # pragma: no cover - the extra is installed where tests run
    raise MissingExtraError("opencv-python-headless", "drawing the view") from exc

RGB = tuple[int, int, int]

#: The colour of each class (RGB): none of them is a jet colour, and boxes get a black
#: outline, so they stand out on the depth image and on the dark map.
CLASS_COLOURS: dict[str, RGB] = {
    "background": (150, 150, 150),
    "pedestrian": (255, 255, 255),
    "wheelchair": (255, 60, 255),
    "push_wheelchair": (170, 110, 255),
    "crutches": (255, 170, 0),
    "walker": (0, 255, 140),
}
#: Two letters per class, under the bars of a track's class chart.
CLASS_CODES: dict[str, str] = {
    "background": "bg",
    "pedestrian": "pe",
    "wheelchair": "wc",
    "push_wheelchair": "pw",
    "crutches": "cr",
    "walker": "wa",
}
#: The header's colour of each guidance state.
STATE_COLOURS: dict[str, RGB] = {
    "waiting": (200, 200, 200),
    "observing": (120, 220, 255),
    "deciding": (120, 220, 255),
    "announcing": (120, 255, 120),
    "guiding": (120, 255, 120),
    "arrived": (120, 255, 120),
    "returning": (200, 200, 255),
    "blocked": (255, 170, 60),
    "fault": (255, 80, 80),
}

FONT = cv2.FONT_HERSHEY_SIMPLEX


@dataclass(frozen=True)
class ViewStyle:
    """Sizes and colours of the view (module docstring). ``width`` and ``height`` must be
    even (H.264 in yuv420p halves both for the colour planes)."""

    width: int = 1280
    height: int = 540
    header_px: int = 48
    depth_panel_width: int = 768  # the map gets the rest of the width
    depth_range_m: tuple[float, float] = (0.5, 8.0)  # jet's first and last colour
    map_extent_m: float = 12.0  # metres across the map panel's shorter side
    grid_m: float = 1.0
    velocity_arrow_s: float = 1.0  # a track's arrow: the way it covers in this long
    robot_radius_m: float = 0.225  # the Robotino's footprint
    fov_range_m: float = 8.0  # how far the field-of-view lines reach
    proposal_alpha: float = 0.2
    proposal_colour: RGB = (255, 255, 255)
    class_colours: Mapping[str, RGB] = field(default_factory=lambda: dict(CLASS_COLOURS))
    background: RGB = (24, 24, 24)
    map_background: RGB = (34, 34, 34)
    grid_colour: RGB = (56, 56, 56)
    axis_colour: RGB = (90, 90, 90)
    area_colour: RGB = (60, 160, 60)
    route_colour: RGB = (130, 130, 130)
    route_highlight: RGB = (255, 220, 0)
    robot_colour: RGB = (235, 235, 235)
    text_colour: RGB = (230, 230, 230)

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if value < 64 or value % 2:
                raise ValueError(f"{name} = {value} must be even and at least 64 (H.264)")
        if not 0 <= self.header_px < self.height - 16:
            raise ValueError(f"header_px = {self.header_px} leaves no room under it")
        if not 16 <= self.depth_panel_width <= self.width - 16:
            raise ValueError(
                f"depth_panel_width = {self.depth_panel_width} must leave room for the map"
            )
        lo, hi = self.depth_range_m
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
            raise ValueError(f"depth_range_m = {self.depth_range_m} must be 0 <= lo < hi")
        for name in ("map_extent_m", "grid_m", "robot_radius_m", "fov_range_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} = {getattr(self, name)} must be > 0")
        if not 0 <= self.proposal_alpha <= 1:
            raise ValueError(f"proposal_alpha = {self.proposal_alpha} must be in [0, 1]")

    def colour(self, cls: str) -> RGB:
        """The colour of a class name (grey for one without a colour)."""
        return tuple(self.class_colours.get(cls, (150, 150, 150)))  # type: ignore[return-value]


@dataclass(frozen=True)
class Layout:
    """Where things go in the output image for one depth-image size (module docstring):
    the depth image's scale and top-left corner, its drawn size, the map panel's
    rectangle (x, y, width, height) and its pixels per metre."""

    style: ViewStyle
    depth_size: tuple[int, int]  # (width, height) of the depth image
    depth_scale: float
    depth_origin: tuple[int, int]
    depth_view_size: tuple[int, int]
    map_rect: tuple[int, int, int, int]
    px_per_m: float

    @property
    def depth_panel_rect(self) -> tuple[int, int, int, int]:
        """(x, y, width, height) of the depth panel."""
        s = self.style
        return 0, s.header_px, s.depth_panel_width, s.height - s.header_px

    @property
    def map_centre(self) -> tuple[float, float]:
        """The map panel's centre (output pixels), where the robot is drawn."""
        x, y, w, h = self.map_rect
        return x + w / 2.0, y + h / 2.0


def view_layout(style: ViewStyle, depth_width: int, depth_height: int) -> Layout:
    """The :class:`Layout` of a ``depth_width`` x ``depth_height`` depth image."""
    if depth_width < 1 or depth_height < 1:
        raise ValueError(f"depth image {depth_width}x{depth_height} has no pixels")
    panel_w, panel_h = style.depth_panel_width, style.height - style.header_px
    scale = min(panel_w / depth_width, panel_h / depth_height)
    view_w = max(1, min(panel_w, round(depth_width * scale)))
    view_h = max(1, min(panel_h, round(depth_height * scale)))
    origin = ((panel_w - view_w) // 2, style.header_px)
    map_rect = (panel_w, style.header_px, style.width - panel_w, panel_h)
    px_per_m = min(map_rect[2], map_rect[3]) / style.map_extent_m
    return Layout(
        style, (depth_width, depth_height), scale, origin, (view_w, view_h), map_rect, px_per_m
    )


def _px(value: float) -> int:
    """A coordinate to the nearest pixel (halves up)."""
    return math.floor(value + 0.5)


def _finite(values: Any) -> bool:
    return bool(np.isfinite(np.asarray(values, dtype=float)).all())


def _clamp(value: int, limit: int = 1 << 20) -> int:
    return max(-limit, min(limit, value))


def depth_point_to_view(u: float, v: float, layout: Layout) -> tuple[int, int]:
    """Depth-image pixel coordinates (u, v) -> output pixel (x, y) (module docstring)."""
    x0, y0 = layout.depth_origin
    return _px(x0 + layout.depth_scale * u), _px(y0 + layout.depth_scale * v)


def depth_box_to_view(
    box: tuple[float, float, float, float] | np.ndarray, layout: Layout
) -> tuple[int, int, int, int]:
    """A depth-image box (x1, y1, x2, y2) -> the output pixels (x1, y1, x2, y2) where its
    lines are drawn."""
    x1, y1 = depth_point_to_view(float(box[0]), float(box[1]), layout)
    x2, y2 = depth_point_to_view(float(box[2]), float(box[3]), layout)
    return x1, y1, x2, y2


def world_to_map(
    point: tuple[float, float], centre: tuple[float, float], layout: Layout
) -> tuple[int, int]:
    """A world (odometry) point (x, y) -> output pixel (x, y) of the map centred on the
    world point ``centre`` (the robot): +x up, +y left (module docstring)."""
    cx, cy = layout.map_centre
    k = layout.px_per_m
    return _px(cx - (point[1] - centre[1]) * k), _px(cy - (point[0] - centre[0]) * k)


def ellipse_points(
    mean: tuple[float, float], cov: np.ndarray, sigmas: float = 2.0, n: int = 48
) -> np.ndarray:
    """(n, 2) world points of the ``sigmas``-sigma ellipse of a 2-D Gaussian: with
    cov = V diag(l1, l2) V^T, mean + sigmas (sqrt(l1) cos a v1 + sqrt(l2) sin a v2)."""
    values, vectors = np.linalg.eigh(np.asarray(cov, dtype=float).reshape(2, 2))
    radii = sigmas * np.sqrt(np.clip(values, 0.0, None))
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    unit = np.stack([np.cos(a) * radii[0], np.sin(a) * radii[1]], axis=1)
    return np.asarray(mean, dtype=float)[None, :] + unit @ vectors.T


# -- text --------------------------------------------------------------------------------


def ascii_text(text: str) -> str:
    """``text`` in the ASCII the Hershey fonts have: accents dropped, the rest "?"."""
    decomposed = unicodedata.normalize("NFKD", text)
    out = "".join(c for c in decomposed if not unicodedata.combining(c))
    return "".join(c if 32 <= ord(c) < 127 else "?" for c in out)


def _text(
    image: np.ndarray,
    text: str,
    org: tuple[int, int],
    colour: RGB,
    scale: float = 0.5,
    thickness: int = 1,
    max_width: int | None = None,
) -> int:
    """Write ``text`` with its baseline's left end at ``org``, cut with "..." to
    ``max_width`` pixels; returns its width."""
    text = ascii_text(text)
    width = cv2.getTextSize(text, FONT, scale, thickness)[0][0]
    if max_width is not None and width > max_width:
        while text and cv2.getTextSize(text + "...", FONT, scale, thickness)[0][0] > max_width:
            text = text[:-1]
        text += "..."
        width = cv2.getTextSize(text, FONT, scale, thickness)[0][0]
    cv2.putText(image, text, org, FONT, scale, colour, thickness, cv2.LINE_AA)
    return width


def _label(image: np.ndarray, text: str, org: tuple[int, int], colour: RGB, scale: float) -> None:
    """``text`` on a black box whose bottom-left corner is ``org``."""
    text = ascii_text(text)
    (w, h), base = cv2.getTextSize(text, FONT, scale, 1)
    x, y = org
    cv2.rectangle(image, (x, y - h - base - 2), (x + w + 4, y), (0, 0, 0), -1)
    cv2.putText(image, text, (x + 2, y - base), FONT, scale, colour, 1, cv2.LINE_AA)


# -- the view ------------------------------------------------------------------------------


def draw_view(
    view: ViewFrame,
    guidance: GuidanceConfig | None = None,
    navigation: NavigationConfig | None = None,
    style: ViewStyle | None = None,
) -> np.ndarray:
    """The view of one frame: a (style.height, style.width, 3) uint8 RGB image (module
    docstring). ``guidance`` and ``navigation`` give the area of interest, home and the
    routes (default: their dataclass defaults)."""
    guidance = guidance or GuidanceConfig()
    navigation = navigation or NavigationConfig()
    style = style or ViewStyle()
    depth = np.asarray(view.frame.depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be a 2-D image, got shape {depth.shape}")
    layout = view_layout(style, depth.shape[1], depth.shape[0])
    canvas = np.empty((style.height, style.width, 3), np.uint8)
    canvas[:] = style.background
    px, py, pw, ph = layout.depth_panel_rect
    canvas[py : py + ph, px : px + pw] = _depth_panel(view, depth, layout)
    mx, my, mw, mh = layout.map_rect
    canvas[my : my + mh, mx : mx + mw] = _map_panel(view, guidance, navigation, layout)
    _header(canvas, view, style)
    return canvas


def _header(canvas: np.ndarray, view: ViewFrame, style: ViewStyle) -> None:
    if style.header_px < 20:
        return
    estimate = view.estimate
    n_tracks, n_det = len(estimate.people), len(estimate.detections)
    x = 10
    first = 20
    x += _text(
        canvas,
        f"t {view.t:8.2f} s   frame {view.frame.seq}   state ",
        (x, first),
        style.text_colour,
    )
    state = view.state or "-"
    x += _text(canvas, state, (x, first), STATE_COLOURS.get(state, style.text_colour), 0.5, 2)
    summary = f"   {n_tracks} track{'s' * (n_tracks != 1)}, {n_det} detection{'s' * (n_det != 1)}"
    decision = view.decision
    if decision:
        summary += (
            f"   decided: track {decision.get('track_id', '?')} {decision.get('class', '?')}"
            f" -> {decision.get('goal', '?')} at {decision.get('speed_mps', '?')} m/s"
        )
    _text(canvas, summary, (x, first), style.text_colour, max_width=style.width - x - 10)
    if style.header_px >= 40:
        said = f'said: "{view.said}"' if view.said else "said: -"
        _text(canvas, said, (10, first + 20), (255, 235, 150), max_width=style.width - 20)


def _depth_panel(view: ViewFrame, depth: np.ndarray, layout: Layout) -> np.ndarray:
    style = layout.style
    _, py, pw, ph = layout.depth_panel_rect
    panel = np.empty((ph, pw, 3), np.uint8)
    panel[:] = style.background
    lo, hi = style.depth_range_m
    image = jet_encode(depth, mode="fixed", min_m=lo, max_m=hi)
    vw, vh = layout.depth_view_size
    shrink = layout.depth_scale < 1.0
    image = cv2.resize(
        image, (vw, vh), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_NEAREST
    )
    x0, y0 = layout.depth_origin[0], layout.depth_origin[1] - py
    panel[y0 : y0 + vh, x0 : x0 + vw] = image

    def box_in_panel(box: Any) -> tuple[int, int, int, int]:
        x1, y1, x2, y2 = depth_box_to_view(box, layout)
        return _clamp(x1), _clamp(y1 - py), _clamp(x2), _clamp(y2 - py)

    proposals = view.proposals
    if proposals is not None and len(proposals) and style.proposal_alpha > 0:
        rois = np.asarray(proposals, dtype=float).reshape(-1, 4)
        rois = rois[np.isfinite(rois).all(axis=1)]
        boxes = np.array([box_in_panel(b) for b in rois], np.int64).reshape(-1, 4)
        corners = np.stack(
            [boxes[:, [0, 1]], boxes[:, [2, 1]], boxes[:, [2, 3]], boxes[:, [0, 3]]], axis=1
        ).astype(np.int32)
        mask = np.zeros(panel.shape[:2], np.uint8)
        cv2.polylines(mask, list(corners), True, 255, 1)
        on = mask > 0
        colour = np.asarray(style.proposal_colour, np.float32)
        mixed = panel[on] * (1.0 - style.proposal_alpha) + colour * style.proposal_alpha
        panel[on] = np.clip(np.rint(mixed), 0, 255).astype(np.uint8)

    for det in view.estimate.detections:
        if not _finite(det.box):
            continue
        colour = style.colour(CLASSES[int(det.label)])
        x1, y1, x2, y2 = box_in_panel(det.box)
        cv2.rectangle(panel, (x1, y1), (x2, y2), colour, 1)
        _text(panel, f"{det.score:.2f}", (x1, y2 + 13), colour, 0.4)

    for track in view.estimate.people:
        if track.box is not None and _finite(track.box):
            _track_box(panel, track, box_in_panel(track.box), style)

    _depth_scale_bar(panel, style)
    for k, note in enumerate(view.estimate.notes[:3]):
        _label(panel, note, (4, ph - 4 - 18 * k), (255, 200, 120), 0.45)
    return panel


def _track_box(
    panel: np.ndarray, track: TrackedPerson, box: tuple[int, int, int, int], style: ViewStyle
) -> None:
    """A track's box with its label above and its class-probability chart beside it."""
    colour = style.colour(track.label)
    x1, y1, x2, y2 = box
    thickness = 2 if track.is_matched else 1
    cv2.rectangle(panel, (x1, y1), (x2, y2), (0, 0, 0), thickness + 2)
    cv2.rectangle(panel, (x1, y1), (x2, y2), colour, thickness)
    text = f"#{track.track_id} {track.label} {track.probability:.2f}"
    if track.is_occluded:
        text += " occluded"
    if y1 - 20 >= 0:
        _label(panel, text, (x1, y1 - 3), colour, 0.45)
    else:
        _label(panel, text, (x1 + 3, y1 + 20), colour, 0.45)
    _class_chart(panel, track, (x1, y1, x2, y2), style)


#: The class chart's bar pitch, bar width and bar height (pixels).
CHART_PITCH, CHART_BAR, CHART_HEIGHT = 16, 8, 30


def _class_chart(
    panel: np.ndarray, track: TrackedPerson, box: tuple[int, int, int, int], style: ViewStyle
) -> None:
    """Bars of p(class) in the class colours with the class codes under them, right of
    the box (left of it when there is no room)."""
    probs = np.asarray(track.class_probs, dtype=float).reshape(-1)
    n = min(len(probs), len(CLASSES))
    width, height = n * CHART_PITCH + 4, CHART_HEIGHT + 18
    ph, pw = panel.shape[:2]
    x1, y1, x2, _ = box
    x = x2 + 6
    if x + width > pw:
        x = x1 - 6 - width
    x = max(0, min(pw - width, x))
    y = max(0, min(ph - height, y1))
    cv2.rectangle(panel, (x, y), (x + width, y + height), (0, 0, 0), -1)
    for i in range(n):
        p = float(np.clip(probs[i], 0.0, 1.0)) if math.isfinite(probs[i]) else 0.0
        colour = style.colour(CLASSES[i])
        bx = x + 4 + i * CHART_PITCH
        base = y + 2 + CHART_HEIGHT
        top = base - max(1, _px(p * CHART_HEIGHT))
        cv2.rectangle(panel, (bx, top), (bx + CHART_BAR - 1, base), colour, -1)
        _text(panel, CLASS_CODES[CLASSES[i]], (bx - 2, y + height - 3), colour, 0.3)


def _depth_scale_bar(panel: np.ndarray, style: ViewStyle) -> None:
    """The jet colours from the near to the far end of the range, bottom right."""
    ph, pw = panel.shape[:2]
    width = 128
    if pw < width + 100 or ph < 40:
        return
    x, y = pw - width - 44, ph - 14
    bar = JET_LUT[np.linspace(0, 255, width).astype(int)]
    panel[y : y + 8, x : x + width] = bar[None, :, :]
    lo, hi = style.depth_range_m
    _text(panel, f"{lo:g}", (x - 26, y + 8), style.text_colour, 0.35)
    _text(panel, f"{hi:g} m", (x + width + 4, y + 8), style.text_colour, 0.35)


def _map_panel(
    view: ViewFrame, guidance: GuidanceConfig, navigation: NavigationConfig, layout: Layout
) -> np.ndarray:
    style = layout.style
    mx, my, mw, mh = layout.map_rect
    panel = np.empty((mh, mw, 3), np.uint8)
    panel[:] = style.map_background
    odom = view.frame.odom
    centre = (float(odom.x), float(odom.y))
    k = layout.px_per_m

    def at(point: tuple[float, float]) -> tuple[int, int]:
        x, y = world_to_map(point, centre, layout)
        return _clamp(x - mx), _clamp(y - my)  # far points stay in OpenCV's int range

    # grid: world lines x = i g and y = j g within sight
    g = style.grid_m
    half = max(mw, mh) / (2.0 * k) + g
    for i in range(math.floor((centre[0] - half) / g), math.ceil((centre[0] + half) / g) + 1):
        x = i * g
        colour = style.axis_colour if abs(x) < 1e-9 else style.grid_colour
        cv2.line(panel, at((x, centre[1] - half)), at((x, centre[1] + half)), colour, 1)
    for j in range(math.floor((centre[1] - half) / g), math.ceil((centre[1] + half) / g) + 1):
        y = j * g
        colour = style.axis_colour if abs(y) < 1e-9 else style.grid_colour
        cv2.line(panel, at((centre[0] - half, y)), at((centre[0] + half, y)), colour, 1)

    yaw = float(odom.yaw)

    def ahead(bearing: float, distance: float) -> tuple[float, float]:
        return (
            centre[0] + distance * math.cos(yaw + bearing),
            centre[1] + distance * math.sin(yaw + bearing),
        )

    # the camera's horizontal field of view (pinhole edges, mount yaw; pitch ignored)
    intr, mount = view.frame.intrinsics, view.frame.mount
    if intr.fx > 0:
        left = math.atan2(intr.cx, intr.fx) + mount.yaw
        right = -math.atan2(intr.width - intr.cx, intr.fx) + mount.yaw
        for bearing in (left, right):
            cv2.line(panel, at(centre), at(ahead(bearing, style.fov_range_m)), (80, 80, 110), 1)

    # the area of interest
    half_angle = math.radians(guidance.area_half_angle_deg)
    arc = np.linspace(-half_angle, half_angle, 24)
    wedge = np.array([at(centre), *(at(ahead(a, guidance.area_distance_m)) for a in arc)], np.int32)
    overlay = panel.copy()
    cv2.fillPoly(overlay, [wedge], style.area_colour)
    cv2.addWeighted(overlay, 0.35, panel, 0.65, 0.0, dst=panel)
    cv2.polylines(panel, [wedge], True, style.area_colour, 1, cv2.LINE_AA)

    # routes, goals, home
    home = navigation.home
    home_xy = (float(home[0]), float(home[1]))
    goal = (view.decision or {}).get("goal")
    for name in ("stairs", "elevator"):
        if name == goal:
            continue  # drawn last, on top
        _route(panel, at, navigation, name, home_xy, style.route_colour, 1, k)
    if goal in ("stairs", "elevator"):
        _route(panel, at, navigation, goal, home_xy, style.route_highlight, 3, k)
    _pose_marker(panel, at, home_xy, math.radians(float(home[2])), "home", (180, 200, 255), k)

    # detections' floor positions
    for det in view.estimate.detections:
        x, y = det.position_world
        if math.isfinite(x) and math.isfinite(y):
            px, py = at((float(x), float(y)))
            colour = style.colour(CLASSES[int(det.label)])
            cv2.drawMarker(panel, (px, py), colour, cv2.MARKER_TILTED_CROSS, 8, 1)

    # the robot
    rx, ry = at(centre)
    radius = max(3, _px(style.robot_radius_m * k))
    cv2.circle(panel, (rx, ry), radius, style.robot_colour, 2, cv2.LINE_AA)
    cv2.line(panel, (rx, ry), at(ahead(0.0, style.robot_radius_m + 0.25)), style.robot_colour, 2)

    for track in view.estimate.people:
        _map_track(panel, at, track, style)

    _legend(panel, style)
    _text(panel, f"grid {g:g} m", (mw - 80, 16), style.text_colour, 0.4)
    return panel


def _route(
    panel: np.ndarray,
    at: Any,
    navigation: NavigationConfig,
    goal: str,
    home: tuple[float, float],
    colour: RGB,
    thickness: int,
    k: float,
) -> None:
    """The route home -> waypoints of ``goal``, its goal pose and name."""
    waypoints, final_yaw = navigation.route(goal)
    points = np.array([at(home), *(at(p) for p in waypoints)], np.int32)
    cv2.polylines(panel, [points], False, colour, thickness, cv2.LINE_AA)
    _pose_marker(panel, at, waypoints[-1], final_yaw, goal, colour, k)


def _pose_marker(
    panel: np.ndarray,
    at: Any,
    xy: tuple[float, float],
    yaw: float,
    name: str,
    colour: RGB,
    k: float,
) -> None:
    """A pose: a ring, an arrow of 0.5 m along its heading and its name."""
    px, py = at(xy)
    tip = at((xy[0] + 0.5 * math.cos(yaw), xy[1] + 0.5 * math.sin(yaw)))
    cv2.circle(panel, (px, py), max(4, _px(0.12 * k)), colour, 1, cv2.LINE_AA)
    cv2.arrowedLine(panel, (px, py), tip, colour, 1, cv2.LINE_AA, tipLength=0.3)
    _text(panel, name, (px + 8, py + 14), colour, 0.4)


def _map_track(panel: np.ndarray, at: Any, track: TrackedPerson, style: ViewStyle) -> None:
    """A track on the map: 2-sigma ellipse, velocity arrow, dot and id."""
    colour = style.colour(track.label)
    position = (float(track.position[0]), float(track.position[1]))
    if not all(map(math.isfinite, position)):
        return
    cov = np.asarray(track.position_cov, dtype=float)
    if cov.shape == (2, 2) and np.isfinite(cov).all():
        ring = np.array([at(tuple(p)) for p in ellipse_points(position, cov)], np.int32)
        cv2.polylines(panel, [ring], True, colour, 1, cv2.LINE_AA)
    px, py = at(position)
    vx, vy = (float(v) for v in track.velocity)
    if math.isfinite(vx) and math.isfinite(vy) and math.hypot(vx, vy) > 0.02:
        s = style.velocity_arrow_s
        tip = at((position[0] + vx * s, position[1] + vy * s))
        cv2.arrowedLine(panel, (px, py), tip, colour, 2, cv2.LINE_AA, tipLength=0.25)
    cv2.circle(panel, (px, py), 6, (0, 0, 0), -1)
    if track.is_matched:
        cv2.circle(panel, (px, py), 5, colour, -1)
    else:
        cv2.circle(panel, (px, py), 5, colour, 2)
    _text(panel, f"#{track.track_id}", (px + 8, py - 6), colour, 0.45)


def _legend(panel: np.ndarray, style: ViewStyle) -> None:
    """The class colours along the map's bottom edge."""
    ph, pw = panel.shape[:2]
    x, y = 6, ph - 8
    for cls in CLASSES[1:]:
        colour = style.colour(cls)
        name = cls.replace("_", " ")
        width = cv2.getTextSize(name, FONT, 0.38, 1)[0][0]
        if x + 14 + width > pw:
            break
        cv2.rectangle(panel, (x, y - 8), (x + 8, y), colour, -1)
        _text(panel, name, (x + 11, y), colour, 0.38)
        x += 11 + width + 10
