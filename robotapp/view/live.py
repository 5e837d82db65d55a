"""The live operator view: Foxglove's WebSocket protocol, served by foxglove-sdk, and the
same channels kept in an MCAP file (``[view] mcap``).

Why Foxglove (docs/view.md): the operator needs nothing of ours - the Foxglove app
(desktop or browser) connects to ``ws://HOST:PORT`` and shows images, 3D scenes and
logs from the standard schemas below; the SDK is a 19 MB wheel with the server
built in (Rerun's is 170 MB and its viewer must match the SDK's version); it is the
common tool of robotics teams (ROS 2 bridges speak the same protocol); and the
server is bound to loopback unless ``[view] host`` says otherwise (an SSH tunnel
``ssh -L 8765:localhost:8765 robot`` reaches it without opening a port).

Topics (:data:`~robotapp.view.topics.TOPIC_SCHEMAS`; the frames are those of
:mod:`robotapp.view.topics`: ``odom``, ``base_link``, ``camera_depth_optical_frame``):

- ``/view`` (CompressedImage, JPEG): the operator view of :func:`draw_view` - the
  same picture as ``robotapp view`` and the videos (a picture: no frame id);
- ``/depth`` (CompressedImage, JPEG of the jet-coloured depth, in the optical frame),
  ``/depth/camera_info`` (CameraCalibration of the depth image), ``/depth/raw``
  (RawImage ``16UC1``: millimetres, 0 = no reading) and ``/depth/annotations``
  (ImageAnnotations: detections and track boxes with labels);
- ``/map`` (SceneUpdate in ``odom``): the robot, each track (sphere, velocity arrow,
  id and class), the stairs and elevator routes, the area of interest;
- ``/tf`` (FrameTransforms): ``odom`` -> ``base_link`` from the frame's odometry and
  ``base_link`` -> ``camera_depth_optical_frame`` from the camera's mount;
- ``/guidance`` (Log): each new guidance state and spoken line.

Every message of a frame carries the frame's capture time (its stamp on the app's
clock, placed in the day by ``epoch_offset``), as its header stamp and its log time.

Timing contract: :meth:`LiveView.offer` is called from the perception thread and
returns at once - it only swaps the newest frame into a one-slot mailbox (``lossless``,
under a virtual clock: it waits until the view's thread has taken the previous frame,
so every frame is seen and the run repeats exactly). A thread of the view's own draws,
encodes and publishes at most ``rate_hz`` frames per second of the frames' own time,
and only the topics that have a sink - a client subscribed to them, or the MCAP file
(without either, nothing is drawn).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.behaviors.guidance import GuidanceConfig
from robotapp.behaviors.navigation import NavigationConfig
from robotapp.common.classes import CLASSES
from robotapp.perception.detection.encoding import jet_encode
from robotapp.view.config import ViewConfig, is_loopback
from robotapp.view.draw import ViewStyle, draw_view
from robotapp.view.errors import MissingExtraError
from robotapp.view.frame import ViewFrame
from robotapp.view.topics import (
    ODOM_FRAME,
    OPTICAL_FRAME,
    TOPIC_SCHEMAS,
    camera_calibration,
    frame_transforms,
    raw_depth,
)

log = logging.getLogger("robotapp.view")

TOPICS = tuple(TOPIC_SCHEMAS)
JPEG_QUALITY = 80


def _import_foxglove() -> Any:
    try:
        import foxglove
    except ImportError as exc:
        raise MissingExtraError(
            f"the live view needs foxglove-sdk ({exc}); install it with "
            "`pip install 'robotapp[view]'` (make setup does)"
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


def _channels(context: Any) -> dict[str, Any]:
    """One channel per topic of TOPIC_SCHEMAS, on ``context``."""
    from foxglove import channels as ch

    kinds = {
        "foxglove.CompressedImage": ch.CompressedImageChannel,
        "foxglove.CameraCalibration": ch.CameraCalibrationChannel,
        "foxglove.RawImage": ch.RawImageChannel,
        "foxglove.ImageAnnotations": ch.ImageAnnotationsChannel,
        "foxglove.SceneUpdate": ch.SceneUpdateChannel,
        "foxglove.FrameTransforms": ch.FrameTransformsChannel,
        "foxglove.Log": ch.LogChannel,
    }
    return {topic: kinds[schema](topic, context=context) for topic, schema in TOPIC_SCHEMAS.items()}


class LiveView:
    """Publishes the operator view (module docstring) to what ``config`` asks for: the
    server when ``live`` is on, the MCAP file when ``mcap`` names one. ``start()`` opens
    them (``OSError`` naming the address when the server cannot start: the port taken, a
    bad host; :class:`~robotapp.view.errors.McapError` naming the file), ``offer()``
    hands it a frame, ``stop()`` ends the thread, finishes the file (``mcap_written``)
    and stops the server."""

    def __init__(
        self,
        config: ViewConfig,
        guidance: GuidanceConfig | None = None,
        navigation: NavigationConfig | None = None,
        style: ViewStyle | None = None,
        *,
        lossless: bool = False,
        epoch_offset: float | None = None,
        metadata: dict[str, str] | None = None,
    ) -> None:
        self.config = config
        self.guidance = guidance or GuidanceConfig()
        self.navigation = navigation or NavigationConfig()
        self.style = style or ViewStyle()
        self.lossless = lossless
        #: seconds to add to a frame's stamp for the epoch time of its messages (None:
        #: taken at the first frame published, as wall clock minus its stamp)
        self.epoch_offset = epoch_offset
        self.metadata = metadata
        self.offered = 0
        self.published = 0
        self.skipped = 0  # frames taken but within the rate limit's period
        self.errors = 0
        self.mcap_written: Path | None = None  # the finished MCAP file, after stop()
        self._fox = _import_foxglove()
        self._server: Any = None
        self._mcap: Any = None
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
        # the context must outlive start(): dropping its Python object detaches the channels
        context = self._context = self._fox.Context()
        self._channels = _channels(context)
        if self.config.live:
            try:
                self._server = self._fox.start_server(
                    name="robotapp",
                    host=self.config.host,
                    port=self.config.port,
                    context=context,
                )
            except Exception as exc:  # the SDK's FoxgloveError: the port taken, a bad address
                self._close_channels()
                raise OSError(
                    f"live view: cannot serve on {self.config.host}:{self.config.port} "
                    f"([view] host, port): {exc}"
                ) from None
        if self.config.mcap:
            from robotapp.view.mcap_file import McapFile

            try:
                self._mcap = McapFile(self.config.mcap, context, self.metadata)
            except Exception:
                self._close_channels()
                self._stop_server()
                raise
        self._thread = threading.Thread(target=self._run, name="live-view", daemon=True)
        self._thread.start()
        if self._server is not None:
            log.info("live view: ws://%s:%d (Foxglove)", self.config.host, self.port)
            if not is_loopback(self.config.host):
                log.warning(
                    "live view: served on %s:%d beyond this machine ([view] allow_remote): "
                    "anyone on a network that reaches this port sees the depth images, the "
                    "people tracked and the map, without a password",
                    self.config.host,
                    self.port,
                )
        if self._mcap is not None:
            log.info("live view: recording to %s (MCAP)", self._mcap.path)

    def offer(self, view: ViewFrame) -> None:
        """Make ``view`` the next frame to publish (replacing one not yet taken; when
        ``lossless``, after the view's thread has taken the one before)."""
        with self._cond:
            if self.lossless:
                while self._slot is not None and not self._stop and self._alive():
                    self._cond.wait(0.5)
            self._slot = view
            self.offered += 1
            self._cond.notify_all()

    def _alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stop(self, timeout: float = 2.0) -> None:
        """End the thread, close the channels, finish the MCAP file, stop the server."""
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                log.error("live view: the publishing thread did not end in %.1f s", timeout)
        self._close_channels()
        if self._mcap is not None:
            mcap, self._mcap = self._mcap, None
            try:
                self.mcap_written = mcap.close()
            except Exception as exc:
                log.error("%s", exc)
        self._stop_server()

    def _close_channels(self) -> None:
        for channel in self._channels.values():
            channel.close()
        self._channels = {}

    def _stop_server(self) -> None:
        if self._server is not None:
            self._server.stop()
            self._server = None

    # -- the publishing thread ---------------------------------------------------------
    def _run(self) -> None:
        period = 1.0 / self.config.rate_hz
        next_stamp = -math.inf  # the rate limit's grid, on the frames' own time
        last_stamp = -math.inf
        while True:
            with self._cond:
                while self._slot is None and not self._stop:
                    self._cond.wait()
                if self._stop and (self._slot is None or not self.lossless):
                    return  # lossless: the frame offered last is still taken
                view, self._slot = self._slot, None
                self._cond.notify_all()  # a lossless offer() waits for the empty slot
            stamp = float(view.frame.stamp)
            if last_stamp <= stamp < next_stamp:
                self.skipped += 1
                continue
            # one frame per period on average: the grid moves on by a period, or restarts
            # at this frame after a gap (or a stamp that went back)
            on_grid = last_stamp <= stamp < next_stamp + period
            next_stamp = next_stamp + period if on_grid else stamp + period
            last_stamp = stamp
            try:
                self.publish(view)
                self.published += 1
            except Exception:
                self.errors += 1
                if self.errors <= 3:
                    log.exception("live view: frame %d not published", view.frame.seq)

    def _stamp(self, m: Any, view: ViewFrame) -> tuple[Any, int]:
        """The frame's capture time as a Timestamp and as epoch nanoseconds."""
        stamp = float(view.frame.stamp)
        if self.epoch_offset is None:
            self.epoch_offset = time.time() - stamp
        ns = max(0, round((stamp + self.epoch_offset) * 1e9))
        return m.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000), ns

    def publish(self, view: ViewFrame) -> None:
        """Publish one frame on every topic that has a sink (a subscriber, the file)."""
        m = self._fox.messages
        stamp, ns = self._stamp(m, view)
        c = self._channels
        frame = view.frame
        if c["/tf"].has_sinks():
            c["/tf"].log(frame_transforms(m, frame, stamp), log_time=ns)
        if c["/depth/camera_info"].has_sinks():
            calibration = camera_calibration(m, frame.intrinsics, stamp)
            c["/depth/camera_info"].log(calibration, log_time=ns)
        if c["/depth/raw"].has_sinks():
            raw = raw_depth(m, frame, stamp)
            if raw is not None:
                c["/depth/raw"].log(raw, log_time=ns)
        if c["/depth"].has_sinks():
            lo, hi = self.style.depth_range_m
            jet = jet_encode(np.asarray(frame.depth), mode="fixed", min_m=lo, max_m=hi)
            c["/depth"].log(
                m.CompressedImage(
                    timestamp=stamp, frame_id=OPTICAL_FRAME, data=_jpeg(jet), format="jpeg"
                ),
                log_time=ns,
            )
        if c["/depth/annotations"].has_sinks():
            c["/depth/annotations"].log(self._annotations(m, view, stamp), log_time=ns)
        if c["/view"].has_sinks():
            image = draw_view(view, self.guidance, self.navigation, self.style)
            c["/view"].log(
                m.CompressedImage(timestamp=stamp, frame_id="", data=_jpeg(image), format="jpeg"),
                log_time=ns,
            )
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
            frame_id=ODOM_FRAME,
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
                    frame_id=ODOM_FRAME,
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
                    frame_id=ODOM_FRAME,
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
