"""The live operator view: Foxglove's WebSocket protocol, served by foxglove-sdk.

Why Foxglove (docs/view.md): the operator needs nothing of ours - the Foxglove app
(desktop or browser) connects to ``ws://HOST:PORT`` and shows images, 3D scenes and
logs from the standard schemas below; the SDK is a 19 MB wheel with the server
built in (Rerun's is 170 MB and its viewer must match the SDK's version); it is the
common tool of robotics teams (ROS 2 bridges speak the same protocol); and the
server is bound to loopback unless ``[view] host`` says otherwise (an SSH tunnel
``ssh -L 8765:localhost:8765 robot`` reaches it without opening a port).

Topics (frame ids: ``odom`` = the odometry/world frame, ``base_link`` = the robot):

- ``/view`` (CompressedImage, JPEG): the operator view of :func:`draw_view` - the
  same picture as ``robotapp view`` and the videos;
- ``/depth`` (CompressedImage, JPEG of the jet-coloured depth) and
  ``/depth/annotations`` (ImageAnnotations: detections and track boxes with labels);
- ``/map`` (SceneUpdate in ``odom``): the robot, each track (sphere, velocity arrow,
  id and class), the stairs and elevator routes, the area of interest;
- ``/tf`` (FrameTransforms): ``odom`` -> ``base_link`` from the frame's odometry;
- ``/guidance`` (Log): each new guidance state and spoken line.

Timing contract: :meth:`LiveView.offer` is called from the perception thread and
returns at once - it only swaps the newest frame into a one-slot mailbox. A thread
of the view's own draws, encodes and publishes at most ``rate_hz`` frames a second,
and only the topics some client subscribed to (nothing is drawn while nobody
watches).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

import numpy as np

from robotapp.behaviors.guidance import GuidanceConfig
from robotapp.behaviors.navigation import NavigationConfig
from robotapp.common.classes import CLASSES
from robotapp.perception.detection.encoding import jet_encode
from robotapp.view.config import ViewConfig
from robotapp.view.draw import ViewStyle, draw_view
from robotapp.view.errors import MissingExtraError
from robotapp.view.frame import ViewFrame

log = logging.getLogger("robotapp.view")

TOPICS = ("/view", "/depth", "/depth/annotations", "/map", "/tf", "/guidance")
JPEG_QUALITY = 80


def _import_foxglove() -> Any:
    try:
        import foxglove
    except ImportError as exc:
        raise MissingExtraError(
            f"the live view needs foxglove-sdk ({exc}); install it with "
            "`pip install -e '.[view]'` (make setup does)"
        ) from None
    return foxglove


def _jpeg(rgb: np.ndarray) -> bytes:
    import cv2

    ok, data = cv2.imencode(
        ".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY]
    )
    if not ok:
        raise ValueError("JPEG encoding failed")
    return data.tobytes()


def _yaw_quaternion(m: Any, yaw: float) -> Any:
    return m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _colour(m: Any, rgb: tuple[int, int, int], a: float = 1.0) -> Any:
    return m.Color(r=rgb[0] / 255, g=rgb[1] / 255, b=rgb[2] / 255, a=a)


class LiveView:
    """Serves the operator view (module docstring). ``start()`` opens the server
    (``OSError`` naming the address when it cannot: the port taken, a bad host),
    ``offer()`` hands it a frame, ``stop()`` ends the thread and the server."""

    def __init__(
        self,
        config: ViewConfig,
        guidance: GuidanceConfig | None = None,
        navigation: NavigationConfig | None = None,
        style: ViewStyle | None = None,
    ) -> None:
        self.config = config
        self.guidance = guidance or GuidanceConfig()
        self.navigation = navigation or NavigationConfig()
        self.style = style or ViewStyle()
        self.offered = 0
        self.published = 0
        self.errors = 0
        self._fox = _import_foxglove()
        self._server: Any = None
        self._context: Any = None
        self._channels: dict[str, Any] = {}
        self._slot: ViewFrame | None = None
        self._cond = threading.Condition()
        self._stop = False
        self._thread: threading.Thread | None = None
        self._last_state = ""
        self._last_said = ""

    @property
    def port(self) -> int | None:
        """The port served (the free one chosen when ``[view] port = 0``)."""
        return None if self._server is None else int(self._server.port)

    def start(self) -> None:
        fox = self._fox
        from foxglove import channels as ch

        # the context must outlive start(): dropping its Python object detaches the channels
        context = self._context = fox.Context()
        try:
            self._server = fox.start_server(
                name="robotapp", host=self.config.host, port=self.config.port, context=context
            )
        except Exception as exc:  # the SDK's FoxgloveError: the port taken, a bad address
            raise OSError(
                f"live view: cannot serve on {self.config.host}:{self.config.port} ([view] host, "
                f"port): {exc}"
            ) from None
        self._channels = {
            "/view": ch.CompressedImageChannel("/view", context=context),
            "/depth": ch.CompressedImageChannel("/depth", context=context),
            "/depth/annotations": ch.ImageAnnotationsChannel("/depth/annotations", context=context),
            "/map": ch.SceneUpdateChannel("/map", context=context),
            "/tf": ch.FrameTransformsChannel("/tf", context=context),
            "/guidance": ch.LogChannel("/guidance", context=context),
        }
        self._thread = threading.Thread(target=self._run, name="live-view", daemon=True)
        self._thread.start()
        log.info("live view: ws://%s:%d (Foxglove)", self.config.host, self.port)

    def offer(self, view: ViewFrame) -> None:
        """Make ``view`` the next frame to publish (replacing one not yet taken)."""
        with self._cond:
            self._slot = view
            self.offered += 1
            self._cond.notify()

    def stop(self, timeout: float = 2.0) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout)
        for channel in self._channels.values():
            channel.close()
        if self._server is not None:
            self._server.stop()
            self._server = None

    # -- the publishing thread ---------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.config.rate_hz
        next_at = 0.0
        while True:
            with self._cond:
                while self._slot is None and not self._stop:
                    self._cond.wait()
                if self._stop:
                    return
            wait = next_at - time.monotonic()
            if wait > 0:  # rate limit: the newest frame when the period is over
                with self._cond:
                    self._cond.wait_for(lambda: self._stop, timeout=wait)
                    if self._stop:
                        return
            with self._cond:
                view, self._slot = self._slot, None
            if view is None:
                continue
            next_at = time.monotonic() + period
            try:
                self.publish(view)
                self.published += 1
            except Exception:
                self.errors += 1
                if self.errors <= 3:
                    log.exception("live view: frame %d not published", view.frame.seq)

    def publish(self, view: ViewFrame) -> None:
        """Publish one frame on every topic somebody subscribed to."""
        m = self._fox.messages
        now = time.time()
        stamp = m.Timestamp.from_epoch_secs(now)
        ns = int(now * 1e9)
        c = self._channels
        if c["/view"].has_sinks():
            image = draw_view(view, self.guidance, self.navigation, self.style)
            c["/view"].log(
                m.CompressedImage(
                    timestamp=stamp, frame_id="view", data=_jpeg(image), format="jpeg"
                ),
                log_time=ns,
            )
        if c["/depth"].has_sinks():
            lo, hi = self.style.depth_range_m
            jet = jet_encode(np.asarray(view.frame.depth), mode="fixed", min_m=lo, max_m=hi)
            c["/depth"].log(
                m.CompressedImage(
                    timestamp=stamp, frame_id="depth", data=_jpeg(jet), format="jpeg"
                ),
                log_time=ns,
            )
        if c["/depth/annotations"].has_sinks():
            c["/depth/annotations"].log(self._annotations(m, view, stamp), log_time=ns)
        pose = view.frame.odom
        if c["/tf"].has_sinks():
            tf = m.FrameTransform(
                timestamp=stamp,
                parent_frame_id="odom",
                child_frame_id="base_link",
                translation=m.Vector3(x=pose.x, y=pose.y, z=0.0),
                rotation=_yaw_quaternion(m, pose.yaw),
            )
            c["/tf"].log(m.FrameTransforms(transforms=[tf]), log_time=ns)
        if c["/map"].has_sinks():
            c["/map"].log(self._scene(m, view, stamp), log_time=ns)
        for text in self._guidance_lines(view):
            if c["/guidance"].has_sinks():
                c["/guidance"].log(
                    m.Log(timestamp=stamp, level=m.LogLevel.Info, message=text, name="guidance"),
                    log_time=ns,
                )

    def _guidance_lines(self, view: ViewFrame) -> list[str]:
        lines = []
        if view.state and view.state != self._last_state:
            lines.append(f"state: {view.state}")
            self._last_state = view.state
        if view.said and view.said != self._last_said:
            lines.append(f"said: {view.said}")
            self._last_said = view.said
        return lines

    def _box(self, m: Any, box: Any, rgb: tuple[int, int, int], thickness: float) -> Any:
        x1, y1, x2, y2 = (float(v) for v in box)
        corners = [(x1, y1), (x2, y1), (x2, y2), (x1, y2)]
        return m.PointsAnnotation(
            type=m.PointsAnnotationType.LineLoop,
            points=[m.Point2(x=x, y=y) for x, y in corners],
            outline_color=_colour(m, rgb),
            thickness=thickness,
        )

    def _annotations(self, m: Any, view: ViewFrame, stamp: Any) -> Any:
        points, texts = [], []
        for d in view.estimate.detections:
            cls = CLASSES[d.label]
            points.append(self._box(m, d.box, self.style.colour(cls), 1.0))
        for t in view.estimate.people:
            if t.box is None:
                continue
            cls = CLASSES[int(np.argmax(t.class_probs))]
            rgb = self.style.colour(cls)
            points.append(self._box(m, t.box, rgb, 3.0))
            texts.append(
                m.TextAnnotation(
                    timestamp=stamp,
                    position=m.Point2(x=float(t.box[0]), y=float(t.box[1]) - 4.0),
                    text=f"#{t.track_id} {cls} {float(np.max(t.class_probs)):.2f}",
                    font_size=14.0,
                    text_color=_colour(m, rgb),
                    background_color=m.Color(r=0, g=0, b=0, a=0.6),
                )
            )
        return m.ImageAnnotations(timestamp=stamp, points=points, texts=texts)

    def _scene(self, m: Any, view: ViewFrame, stamp: Any) -> Any:
        """The map as a SceneUpdate: the robot with its area, the routes, the tracks."""
        entities = [self._robot_entity(m, view, stamp)]
        entities += self._route_entities(m, view, stamp)
        entities += self._track_entities(m, view, stamp)
        return m.SceneUpdate(entities=entities)

    def _robot_entity(self, m: Any, view: ViewFrame, stamp: Any) -> Any:
        """The robot: a cylinder, its heading and its area of interest."""
        pose = view.frame.odom
        return m.SceneEntity(
            timestamp=stamp,
            frame_id="odom",
            id="robot",
            cylinders=[
                m.CylinderPrimitive(
                    pose=m.Pose(
                        position=m.Vector3(x=pose.x, y=pose.y, z=0.15),
                        orientation=_yaw_quaternion(m, pose.yaw),
                    ),
                    size=m.Vector3(x=0.45, y=0.45, z=0.3),
                    bottom_scale=1.0,
                    top_scale=1.0,
                    color=_colour(m, self.style.robot_colour, 0.8),
                )
            ],
            arrows=[
                m.ArrowPrimitive(
                    pose=m.Pose(
                        position=m.Vector3(x=pose.x, y=pose.y, z=0.32),
                        orientation=_yaw_quaternion(m, pose.yaw),
                    ),
                    shaft_length=0.35,
                    shaft_diameter=0.04,
                    head_length=0.12,
                    head_diameter=0.1,
                    color=_colour(m, self.style.robot_colour),
                )
            ],
            lines=[self._area_line(m, pose)],
        )

    def _route_entities(self, m: Any, view: ViewFrame, stamp: Any) -> list[Any]:
        """The stairs and elevator routes from home, the decided one highlighted."""
        entities = []
        nav = self.navigation
        for name, route in (("stairs", nav.stairs_route), ("elevator", nav.elevator_route)):
            goal = (view.decision or {}).get("goal")
            rgb = self.style.route_highlight if goal == name else self.style.route_colour
            pts = [tuple(nav.home[:2]), *(tuple(p) for p in route)]
            entities.append(
                m.SceneEntity(
                    timestamp=stamp,
                    frame_id="odom",
                    id=f"route/{name}",
                    lines=[
                        m.LinePrimitive(
                            type=m.LinePrimitiveLineType.LineStrip,
                            thickness=0.04,
                            points=[m.Point3(x=float(x), y=float(y), z=0.01) for x, y in pts],
                            color=_colour(m, rgb),
                        )
                    ],
                    texts=[
                        m.TextPrimitive(
                            pose=m.Pose(position=m.Vector3(x=pts[-1][0], y=pts[-1][1], z=0.3)),
                            billboard=True,
                            font_size=14.0,
                            scale_invariant=True,
                            color=_colour(m, rgb),
                            text=name,
                        )
                    ],
                )
            )
        return entities

    def _track_entities(self, m: Any, view: ViewFrame, stamp: Any) -> list[Any]:
        """Each track: a body-sized ellipsoid, its velocity arrow and its class label."""
        entities = []
        for t in view.estimate.people:
            cls = CLASSES[int(np.argmax(t.class_probs))]
            rgb = self.style.colour(cls)
            x, y = (float(v) for v in t.position)
            vx, vy = (float(v) for v in t.velocity)
            speed = math.hypot(vx, vy)
            arrows = []
            if speed > 0.05:
                arrows.append(
                    m.ArrowPrimitive(
                        pose=m.Pose(
                            position=m.Vector3(x=x, y=y, z=0.9),
                            orientation=_yaw_quaternion(m, math.atan2(vy, vx)),
                        ),
                        shaft_length=speed * self.style.velocity_arrow_s,
                        shaft_diameter=0.04,
                        head_length=0.12,
                        head_diameter=0.1,
                        color=_colour(m, rgb),
                    )
                )
            entities.append(
                m.SceneEntity(
                    timestamp=stamp,
                    frame_id="odom",
                    id=f"track/{t.track_id}",
                    lifetime=m.Duration(sec=0, nsec=500_000_000),
                    spheres=[
                        m.SpherePrimitive(
                            pose=m.Pose(position=m.Vector3(x=x, y=y, z=0.9)),
                            size=m.Vector3(x=0.35, y=0.35, z=1.7),
                            color=_colour(m, rgb, 0.7),
                        )
                    ],
                    arrows=arrows,
                    texts=[
                        m.TextPrimitive(
                            pose=m.Pose(position=m.Vector3(x=x, y=y, z=1.95)),
                            billboard=True,
                            font_size=14.0,
                            scale_invariant=True,
                            color=_colour(m, rgb),
                            text=f"#{t.track_id} {cls} {float(np.max(t.class_probs)):.2f}",
                        )
                    ],
                )
            )
        return entities

    def _area_line(self, m: Any, pose: Any) -> Any:
        """The area of interest: a wedge of radius area_distance_m, +-area_half_angle_deg."""
        g = self.guidance
        half = math.radians(g.area_half_angle_deg)
        pts = [(pose.x, pose.y)]
        for k in range(9):
            a = pose.yaw - half + 2 * half * k / 8
            pts.append(
                (pose.x + g.area_distance_m * math.cos(a), pose.y + g.area_distance_m * math.sin(a))
            )
        pts.append((pose.x, pose.y))
        return m.LinePrimitive(
            type=m.LinePrimitiveLineType.LineStrip,
            thickness=0.03,
            points=[m.Point3(x=x, y=y, z=0.02) for x, y in pts],
            color=_colour(m, self.style.area_colour),
        )
