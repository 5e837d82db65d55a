"""The latest-frame mailbox, the perception worker thread, the systemd notifier."""

from __future__ import annotations

import os
import socket
import threading
import time
from pathlib import Path

import numpy as np

from robotapp.common.types import CameraMount, DepthFrame, Intrinsics
from robotapp.drivers.clock import MonotonicClock
from robotapp.perception.passthrough import PassThroughPipeline
from robotapp.runtime.systemd import Notifier
from robotapp.runtime.worker import LatestMailbox, PerceptionWorker


def test_mailbox_keeps_only_the_latest_and_counts_drops() -> None:
    box: LatestMailbox[int] = LatestMailbox()
    for i in range(5):
        box.put(i)
    assert box.take(0) == 4
    assert box.dropped == 4
    assert box.take(0.01) is None


def test_mailbox_wakes_a_waiting_consumer_and_close_releases_it() -> None:
    box: LatestMailbox[str] = LatestMailbox()
    got: list[str | None] = []
    consumer = threading.Thread(target=lambda: got.append(box.take(5)))
    consumer.start()
    time.sleep(0.05)
    box.put("frame")
    consumer.join(1)
    assert got == ["frame"]
    consumer = threading.Thread(target=lambda: got.append(box.take(5)))
    consumer.start()
    box.close()
    consumer.join(1)
    assert not consumer.is_alive() and got[-1] is None


def test_worker_processes_frames_in_its_own_thread_and_beats() -> None:
    clock = MonotonicClock()
    box: LatestMailbox[DepthFrame] = LatestMailbox()
    results = []
    threads = set()

    def on_result(estimate) -> None:
        threads.add(threading.current_thread().name)
        results.append(estimate)

    worker = PerceptionWorker(PassThroughPipeline(), box, on_result, idle_wake_s=0.05)
    worker.start()
    intr = Intrinsics(8, 6, 5.0, 5.0, 3.5, 2.5)
    for seq in range(3):
        box.put(DepthFrame(seq, clock.now(), np.ones((6, 8), np.float32), intr, CameraMount()))
        time.sleep(0.05)
    time.sleep(0.2)
    assert worker.alive(stall_s=0.5)  # idle but beating
    assert [r.seq for r in results] == [0, 1, 2]
    assert threads == {"perception"}
    assert worker.stop(1.0)
    assert not worker.alive(stall_s=0.5)


def test_notifier_sends_datagrams_and_reads_the_watchdog_interval(tmp_path: Path) -> None:
    path = str(tmp_path / "n.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    notifier = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "5000000"})
    assert notifier.watchdog_interval_s == 2.5
    assert notifier.ready() and notifier.watchdog() and notifier.status("a\nb")
    assert notifier.stopping()
    assert [sock.recv(100) for _ in range(4)] == [
        b"READY=1",
        b"WATCHDOG=1",
        b"STATUS=a b",
        b"STOPPING=1",
    ]
    sock.close()


def test_notifier_abstract_socket_and_no_op_outside_systemd() -> None:
    name = f"robotapp-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    assert Notifier({"NOTIFY_SOCKET": "@" + name}).ready()
    assert sock.recv(100) == b"READY=1"
    sock.close()
    quiet = Notifier({})
    assert not quiet.enabled and not quiet.ready() and quiet.watchdog_interval_s is None
    other_pid = Notifier({"NOTIFY_SOCKET": "/x", "WATCHDOG_USEC": "1000", "WATCHDOG_PID": "1"})
    assert other_pid.watchdog_interval_s is None  # the pings are for another process


def test_factory_names_unknown_kinds_and_missing_dependencies() -> None:
    import pytest

    from robotapp.drivers import factory
    from robotapp.drivers.errors import DriverUnavailable

    with pytest.raises(DriverUnavailable, match=r"unknown camera kind 'kinect9'.*playback"):
        factory.make_camera("kinect9", None, MonotonicClock())
    missing = factory.DriverKind(object, "robotapp.drivers.no_such_driver:Thing", "test")
    with pytest.raises(DriverUnavailable, match=r"no_such_driver.*make setup"):
        missing.load()
