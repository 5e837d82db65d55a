"""The Foxglove live view (robotapp/view/live.py) with a real WebSocket client, and the
operator view of a running app ([view] live / video)."""

from __future__ import annotations

import asyncio
import dataclasses
import json
import time
from pathlib import Path

import imageio.v3 as iio
import pytest
import websockets  # the dev extra's Foxglove client

from robotapp.common.types import Pose2D
from robotapp.view import live as live_module
from robotapp.view.config import ViewConfig
from robotapp.view.frame import ViewFrame
from robotapp.view.live import TOPICS, LiveView
from robotapp.view.topics import OPTICAL_FRAME
from tests.test_view import scripted_view

SUBPROTOCOL = "foxglove.sdk.v1"  # the SDK's WebSocket subprotocol
MESSAGE_DATA = 0x01  # binary opcode: [op u8][subscription id u32][log time u64][payload]


def stamped(odom: Pose2D, stamp: float) -> ViewFrame:
    """The scripted view at ``odom``, its frame captured at ``stamp`` (the view's rate
    limit counts the frames' own time)."""
    view = scripted_view(odom)
    return dataclasses.replace(view, frame=dataclasses.replace(view.frame, stamp=stamp), t=stamp)


async def _advertised(ws) -> dict[str, int]:
    """Topic -> channel id from the server's advertise message."""
    while True:
        message = await asyncio.wait_for(ws.recv(), 5)
        if isinstance(message, str):
            data = json.loads(message)
            if data.get("op") == "advertise":
                return {c["topic"]: c["id"] for c in data["channels"]}


async def _collect(port: int, topics: list[str], view_frames, live: LiveView, wait_s: float):
    """Subscribe to ``topics``, offer the frames, gather payloads per topic."""
    received: dict[str, list[bytes]] = {t: [] for t in topics}
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL]) as ws:
        channels = await _advertised(ws)
        assert set(TOPICS) <= set(channels)
        subs = {k + 1: topic for k, topic in enumerate(topics)}
        await ws.send(
            json.dumps(
                {
                    "op": "subscribe",
                    "subscriptions": [{"id": i, "channelId": channels[t]} for i, t in subs.items()],
                }
            )
        )
        await asyncio.sleep(0.3)  # the subscription reaches the server
        for view in view_frames:
            live.offer(view)
            await asyncio.sleep(0.05)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            try:
                message = await asyncio.wait_for(ws.recv(), deadline - time.monotonic())
            except TimeoutError:
                break
            if isinstance(message, bytes) and message[0] == MESSAGE_DATA:
                sub = int.from_bytes(message[1:5], "little")
                received[subs[sub]].append(message[13:])
    return received


def test_a_subscribed_client_receives_the_view_the_map_and_the_guidance_log() -> None:
    live = LiveView(ViewConfig(live=True, port=0, rate_hz=20.0))
    live.start()
    try:
        assert live.port and live.port != 8765
        frames = [stamped(Pose2D(0.1 * k, 0.0, 0.0), 0.1 * k) for k in range(3)]
        got = asyncio.run(
            _collect(live.port, ["/view", "/map", "/tf", "/guidance"], frames, live, 1.5)
        )
    finally:
        live.stop()
    assert got["/view"], "no /view image"
    assert all(b"\xff\xd8\xff" in p for p in got["/view"])  # JPEG inside each image message
    assert any(b"track/7" in p for p in got["/map"])  # the scripted track's entity
    assert any(b"route/stairs" in p for p in got["/map"])
    assert got["/tf"] and any(b"base_link" in p for p in got["/tf"])
    assert any(b"state: observing" in p for p in got["/guidance"])  # said once, not per frame
    assert sum(p.count(b"state: observing") for p in got["/guidance"]) == 1
    assert live.published >= 1 and live.errors == 0


def test_the_camera_topics_are_in_the_optical_frame_of_tf() -> None:
    """/depth, its calibration and the raw depth name the optical frame that /tf links to
    base_link (the mount), as ROS tools expect."""
    live = LiveView(ViewConfig(live=True, port=0, rate_hz=20.0))
    live.start()
    try:
        topics = ["/depth", "/depth/camera_info", "/depth/raw", "/tf"]
        frames = [stamped(Pose2D(0.0, 0.0, 0.0), 0.1 * k) for k in range(2)]
        got = asyncio.run(_collect(live.port, topics, frames, live, 1.5))
    finally:
        live.stop()
    optical = OPTICAL_FRAME.encode()
    assert got["/depth"] and all(optical in p for p in got["/depth"])
    assert got["/depth/camera_info"] and all(
        optical in p and b"plumb_bob" in p for p in got["/depth/camera_info"]
    )
    assert got["/depth/raw"] and all(optical in p and b"16UC1" in p for p in got["/depth/raw"])
    assert all(b"odom" in p and b"base_link" in p and optical in p for p in got["/tf"])
    assert live.errors == 0


def test_nothing_is_drawn_while_nobody_watches(monkeypatch: pytest.MonkeyPatch) -> None:
    drawn: list[int] = []
    monkeypatch.setattr(live_module, "draw_view", lambda view, *a: drawn.append(1))
    live = LiveView(ViewConfig(live=True, port=0, rate_hz=50.0))
    live.start()
    try:
        for k in range(5):
            live.offer(stamped(Pose2D(0.0, 0.0, 0.0), 0.03 * k))
            time.sleep(0.03)
        time.sleep(0.2)
    finally:
        live.stop()
    assert live.offered == 5 and live.published >= 1  # frames were taken and "published"
    assert drawn == []  # ... but no topic had a subscriber: nothing drawn or encoded


def test_offer_never_waits_and_the_rate_is_limited() -> None:
    live = LiveView(ViewConfig(live=True, port=0, rate_hz=5.0))
    live.start()
    try:
        views = [stamped(Pose2D(0.0, 0.0, 0.0), 0.0025 * k) for k in range(200)]  # 0..0.5 s
        started = time.perf_counter()
        for view in views:
            live.offer(view)
        offered_in = time.perf_counter() - started
        time.sleep(0.5)
    finally:
        live.stop()
    assert offered_in < 0.05  # a slot swap, never a draw
    assert 1 <= live.published <= 3  # 5 Hz of the frames' time over 0.5 s: 0, 0.2, 0.4


def test_the_port_in_use_is_a_clear_error() -> None:
    first = LiveView(ViewConfig(live=True, port=0))
    first.start()
    try:
        second = LiveView(ViewConfig(live=True, port=first.port))
        with pytest.raises(OSError, match=f"127.0.0.1:{first.port}"):
            second.start()
    finally:
        first.stop()


def test_the_app_records_its_view_and_serves_it(tmp_path: Path) -> None:
    """robotapp run on the dry-run config with the live view on and a video: the run ends
    normally, the live view announced its address, the video has one frame per estimate."""
    from robotapp.cli import main

    events, video = tmp_path / "events.jsonl", tmp_path / "run.mp4"
    code = main(
        [
            "run",
            "--config",
            "config/dry-run.toml",
            "--set",
            "view.live=true",
            "--set",
            "view.port=0",
            "--set",
            f"view.video={video}",
            "--set",
            f"logging.event_log={events}",
            "--set",
            "service.max_runtime_s=3",
        ]
    )
    assert code == 0
    lines = [json.loads(x) for x in events.read_text().splitlines()]
    kinds = [e["event"] for e in lines]
    assert "live_view" in kinds and "view_failed" not in kinds
    url = next(e["url"] for e in lines if e["event"] == "live_view")
    assert url.startswith("ws://127.0.0.1:") and not url.endswith(":0")
    written = next(e for e in lines if e["event"] == "video")
    assert Path(written["path"]) == video and video.stat().st_size > 10_000
    assert sum(1 for _ in iio.imiter(video)) == written["frames"] > 0


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "192.168.0.10", "robot.local"])
def test_a_host_beyond_loopback_needs_allow_remote(host: str) -> None:
    with pytest.raises(ValueError, match="allow_remote = true"):
        ViewConfig(live=True, host=host)
    ViewConfig(live=True, host=host, allow_remote=True)  # said explicitly: allowed
    ViewConfig(live=False, host=host)  # nothing served: nothing to allow


@pytest.mark.parametrize("host", ["127.0.0.1", "127.0.1.1", "localhost", "::1", "[::1]"])
def test_loopback_hosts_need_nothing(host: str) -> None:
    ViewConfig(live=True, host=host)


def test_serving_beyond_loopback_logs_who_can_see_it(caplog: pytest.LogCaptureFixture) -> None:
    live = LiveView(ViewConfig(live=True, host="0.0.0.0", port=0, allow_remote=True))
    with caplog.at_level("WARNING", logger="robotapp.view"):
        live.start()
        try:
            warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
        finally:
            live.stop()
    assert any("beyond this machine" in w and "anyone" in w for w in warnings), warnings


def test_check_config_refuses_a_remote_view_without_allow_remote() -> None:
    import subprocess
    import sys

    args = [sys.executable, "-m", "robotapp", "check-config", "config/dry-run.toml"]
    args += ["--set", "view.live=true", "--set", "view.host=0.0.0.0"]
    root = Path(__file__).resolve().parents[1]
    result = subprocess.run(args, cwd=root, capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "[view] host" in result.stderr + result.stdout
    assert "allow_remote" in result.stderr + result.stdout
