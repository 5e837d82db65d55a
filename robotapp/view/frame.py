"""What one frame of the operator view shows, and the app's events lined up with frames.

:class:`ViewFrame` is the contract between whoever has the data (the replay of a
recording, :mod:`robotapp.tools.replay`; the live app) and the drawing
(:func:`robotapp.view.draw.draw_view`): the depth frame, perception's estimate (tracks =
``estimate.people``, detections = ``estimate.detections``), the proposals' boxes, and
what the guidance last did.

:class:`ViewState` follows the JSON-lines event log (:mod:`robotapp.runtime.events`,
docs/guidance.md): ``state`` (guidance, ``to``) and ``behaviour`` (the app, ``state``)
events set the state, ``say`` the last spoken line, ``decision`` the decision, which is
dropped again when the guidance is back in a state where nobody is decided
(:data:`robotapp.behaviors.guidance.WAITING_STATES`). :meth:`ViewState.events_until` applies the
events up to a time.

Lining up a recorded events file with a recording's frames (:func:`frame_event_time`):
an event's ``t`` is seconds since the app's event log opened; a recording's stamps are
seconds since its own start. A recording the app made says where its stamps sit on the
events' clock (``recording.json``'s ``app_t0``): ``first_stamp = 0``, ``origin =
app_t0``. Another one does not, and the first frame is put at the ``t`` of the first
``started`` event (the camera has started by then and delivers its first frame right
after; 0 when there is no such event): ``first_stamp = stamp_0``, ``origin =
t_started`` (the choice: :func:`robotapp.tools.replay.events_alignment`). ``offset_s``
(``robotapp view --events-offset``) moves the frames against the events where that is
off::

    t_k = (stamp_k - first_stamp) + origin + offset_s
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robotapp.behaviors.guidance import WAITING_STATES
from robotapp.common.types import DepthFrame
from robotapp.perception.types import PeopleEstimate
from robotapp.view.errors import ViewError

log = logging.getLogger("robotapp.view")


@dataclass(frozen=True)
class ViewFrame:
    """One frame of the view.

    ``frame``: the depth frame (its ``odom`` is the robot's pose on the map);
    ``estimate``: perception's output for it (``people``: the tracks, ``detections``:
    this frame's detections, ``notes``: why a stage had nothing to work with);
    ``proposals``: (R, 4) boxes x1 y1 x2 y2 in depth-image pixels, the ROIs the detector
    scored, or None when not known; ``state``: the guidance state ("" unknown);
    ``said``: the last spoken line (""); ``decision``: the last decision event's fields
    (``track_id``, ``class``, ``goal``, ``speed_mps``, ...) while it holds, else None;
    ``t``: seconds on the events' clock (the replay: :func:`frame_event_time`).
    """

    frame: DepthFrame
    estimate: PeopleEstimate
    proposals: np.ndarray | None = None
    state: str = ""
    said: str = ""
    decision: dict[str, Any] | None = None
    t: float = 0.0


def _event_problem(event: Any) -> str | None:
    """Why ``event`` is not an event object, or None."""
    if not isinstance(event, Mapping):
        return f"expected a JSON object, got {type(event).__name__}"
    t = event.get("t")
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        return f"'t' must be a finite number of seconds, got {t!r}"
    if not isinstance(event.get("event"), str):
        return f"'event' must be a string, got {event.get('event')!r}"
    return None


class ViewState:
    """The guidance state, the last spoken line and the decision, from the app's events.

    ``apply(event)`` takes one event dict (``{"t": ..., "event": kind, ...}``);
    ``events_until(t)`` applies, in order, the events of the timeline given at
    construction whose ``t`` is at most ``t`` (a time earlier than the last one asked
    starts again from the beginning, so the state is always that at ``t``).
    """

    def __init__(self, events: Iterable[Mapping[str, Any]] = ()) -> None:
        self.events: list[Mapping[str, Any]] = list(events)
        for k, event in enumerate(self.events):
            problem = _event_problem(event)
            before = self.events[k - 1]["t"] if k else -math.inf
            if problem is None and event["t"] < before:
                problem = f"'t' = {event['t']} is earlier than the event before ({before})"
            if problem:
                raise ViewError(f"event {k}: {problem}")
        self.reset()

    def reset(self) -> None:
        """Back to before the first event."""
        self.state = ""
        self.said = ""
        self.decision: dict[str, Any] | None = None
        self._next = 0
        self._until = -math.inf

    def apply(self, event: Mapping[str, Any]) -> None:
        """Take one event into the state (kinds the view does not show are ignored)."""
        kind = event.get("event")
        if kind == "state" and isinstance(event.get("to"), str):
            self._set_state(event["to"])
        elif kind == "behaviour" and isinstance(event.get("state"), str):
            self._set_state(event["state"])
        elif kind == "say" and isinstance(event.get("text"), str):
            self.said = event["text"]
        elif kind == "decision":
            self.decision = {k: v for k, v in event.items() if k not in ("t", "event")}
        elif kind == "home":
            self.decision = None

    def _set_state(self, state: str) -> None:
        self.state = state
        if state in WAITING_STATES:  # nobody decided any more: the route is not planned
            self.decision = None

    def events_until(self, t: float) -> list[Mapping[str, Any]]:
        """Apply the timeline's events with ``t`` <= ``t`` not applied yet; returns them."""
        if t < self._until:
            self.reset()
        self._until = t
        start = self._next
        while self._next < len(self.events) and self.events[self._next]["t"] <= t:
            self.apply(self.events[self._next])
            self._next += 1
        return self.events[start : self._next]


def load_events(path: str | Path) -> list[dict[str, Any]]:
    """The events of a JSON-lines event log, in order.

    Blank lines are skipped, and so is an unparsable last line without a final newline
    (an interrupted write, as recordings treat theirs). Anything else that is not a JSON
    object with a finite number ``t`` and a string ``event``, or a ``t`` earlier than the
    line before (the log appends: a second run starts again at 0), raises
    :class:`ViewError` naming the file and line.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ViewError(f"{path}: events file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ViewError(f"{path}: cannot read the events file: {exc}") from None
    lines = text.split("\n")
    events: list[dict[str, Any]] = []
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            event = json.loads(line)
        except json.JSONDecodeError as exc:
            if number == len(lines):  # the last line, no newline after it
                log.warning("%s:%d: incomplete last line ignored", path, number)
                break
            raise ViewError(f"{path}:{number}: not valid JSON: {exc.msg}") from None
        problem = _event_problem(event)
        if problem is None and events and event["t"] < events[-1]["t"]:
            problem = (
                f"'t' = {event['t']} is earlier than the line before ({events[-1]['t']}): "
                "the file holds more than one run (the event log appends); keep one run's lines"
            )
        if problem:
            raise ViewError(f"{path}:{number}: {problem}")
        events.append(event)
    return events


def events_origin(events: Iterable[Mapping[str, Any]]) -> float:
    """The ``t`` of the first ``started`` event (where the first frame is put), else 0."""
    for event in events:
        if event.get("event") == "started":
            return float(event["t"])
    return 0.0


def frame_event_time(
    stamp: float, first_stamp: float, origin: float, offset_s: float = 0.0
) -> float:
    """A recorded frame's time on the events' clock (module docstring):
    t = (stamp - first_stamp) + origin + offset_s."""
    return (float(stamp) - float(first_stamp)) + float(origin) + float(offset_s)
