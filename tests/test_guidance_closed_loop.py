"""Guidance closed loop (issue 8): ``robotapp simulate`` runs the whole app (the real
perception with the shipped model and its tracking parameters, the guidance state
machine, the navigator, the motion governor) in the simulated world on the virtual
clock; the events file and the base's command trace are checked.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from robotapp.behaviors.guidance import GuidanceConfig
from tests.helpers import ROOT, run_robotapp

SCENARIOS = ROOT / "config" / "scenarios" / "guidance"
CLASSES = ("pedestrian", "wheelchair", "push_wheelchair", "crutches", "walker")
GOAL = {"pedestrian": "stairs"} | {c: "elevator" for c in CLASSES[1:]}


def simulate(scenario: str, tmp: Path) -> tuple[list[dict], list[dict], str]:
    """(events, commands, stdout) of one closed-loop run."""
    events, trace = tmp / "events.jsonl", tmp / "commands.jsonl"
    done = run_robotapp(
        "simulate", str(SCENARIOS / f"{scenario}.toml"), "--events", str(events),
        "--set", f"base.trace={trace}", "--quiet", timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    read = lambda p: [json.loads(line) for line in p.read_text().splitlines()]  # noqa: E731
    return read(events), read(trace), done.stdout


def of(events: list[dict], kind: str) -> list[dict]:
    return [e for e in events if e["event"] == kind]


def speeds_between(commands: list[dict], t0: float, t1: float) -> list[float]:
    return [math.hypot(c["vx"], c["vy"]) for c in commands if t0 <= c["t"] <= t1]


@pytest.mark.parametrize("cls", CLASSES)
def test_each_class_alone_is_decided_once_guided_and_the_robot_comes_home(
    cls: str, tmp_path: Path
) -> None:
    events, commands, _ = simulate(cls, tmp_path)
    config = GuidanceConfig()
    (decision,) = of(events, "decision")
    assert decision["class"] == cls
    assert decision["goal"] == GOAL[cls]
    assert decision["waited_s"] >= config.wait_s
    assert decision["probability"] >= config.confidence
    assert decision["speed_mps"] == pytest.approx(config.speed_mps[cls])
    (arrived,) = of(events, "arrived")
    assert arrived["goal"] == GOAL[cls]
    (home,) = of(events, "home")
    assert decision["t"] < arrived["t"] < home["t"]
    # while guiding (decision .. arrival) never faster than the class's limit
    guided = speeds_between(commands, decision["t"], arrived["t"])
    assert max(guided) > 0.5 * config.speed_mps[cls]  # it did drive
    assert max(guided) <= config.speed_mps[cls] + 1e-6
    states = [(e["from"], e["to"]) for e in of(events, "state")]
    assert states[-1] == ("returning", "waiting")  # ends waiting at home
    spoken = [e["text"] for e in of(events, "say")]
    assert any(GOAL[cls] in text for text in spoken)


@pytest.mark.parametrize("scenario", ["passer_by", "brief_stop"])
def test_no_decision_for_a_passer_by_or_a_brief_stop(scenario: str, tmp_path: Path) -> None:
    events, commands, _ = simulate(scenario, tmp_path)
    assert of(events, "decision") == []
    assert max(math.hypot(c["vx"], c["vy"]) for c in commands) == 0.0  # it never drove


def test_two_visitors_one_after_the_other(tmp_path: Path) -> None:
    events, _, stdout = simulate("two_visitors", tmp_path)
    decisions = of(events, "decision")
    assert [(d["class"], d["goal"]) for d in decisions] == [
        ("walker", "elevator"),
        ("pedestrian", "stairs"),
    ]
    homes = [e["t"] for e in of(events, "home")]
    assert any(decisions[0]["t"] < t < decisions[1]["t"] for t in homes)
    assert homes[-1] > decisions[1]["t"]
    assert "simulated two_visitors.toml in" in stdout
