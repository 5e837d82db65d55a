"""``[motion]``: the motion governor's options (:mod:`robotapp.runtime.governor`): its
rate, the speed and acceleration limits, the input deadlines, the odometry checks, the
stopping model's parameters and the scaled-speed warning."""

from __future__ import annotations

from dataclasses import dataclass

from robotapp.common.options import option


@dataclass
class MotionConfig:
    """``[motion]``: the governor's rate and limits (the app's policy, below the base's own)."""

    rate_hz: float = option(10.0, "commands per second sent to the base", min=2.0, max=100.0)
    max_speed_mps: float = option(
        0.6, "planar speed limit |(vx, vy)|", min=0.0, max=2.0, min_exclusive=True
    )
    max_omega_radps: float = option(
        1.2, "turn-rate limit |omega|", min=0.0, max=6.3, min_exclusive=True
    )
    max_accel_mps2: float = option(
        0.4, "planar acceleration limit |d(vx, vy)/dt|", min=0.0, max=5.0, min_exclusive=True
    )
    max_alpha_radps2: float = option(
        1.5, "angular acceleration limit |d omega/dt|", min=0.0, max=20.0, min_exclusive=True
    )
    command_timeout_s: float = option(
        0.5, "zero when the behaviour sent no request for this long", min=0.01, max=5.0
    )
    perception_timeout_s: float = option(
        0.6,
        "zero when the newest perception estimate is of a frame older than this (the outer "
        "bound; the estimate's own deadline, input_grace_s after it was due, comes first)",
        min=0.01,
        max=5.0,
    )
    input_grace_s: float = option(
        0.1,
        "a camera frame, perception estimate or odometry reading counts as missing this long "
        "after it was due (frames: 1 / the camera's rate after the last; estimates: the "
        "larger of that and their own recent interval; odometry: odometry_period_s): the "
        "governor commands zero at that moment, not at its next period (goal: zero within "
        "0.2 s of the due time)",
        min=0.0,
        max=0.5,
    )
    default_camera_rate_hz: float = option(
        10.0,
        "frames per second expected from a camera that does not say its rate "
        "(DepthCamera.nominal_fps), until the median interval of its recent frames says it",
        min=0.5,
        max=200.0,
    )
    odometry_period_s: float = option(
        0.1,
        "a fresh odometry reading is due this long after the one in hand (robotino_rest reads "
        "every state_period_s, 0.05 s; robotino_serial every poll_period_s, 0.02 s; the "
        "simulated bases at each call)",
        min=0.005,
        max=2.0,
    )
    odometry_stall_s: float = option(
        0.5,
        "frozen odometry: a command of at least 0.05 m/s or 0.1 rad/s in force (from 0.3 s "
        "after it began) with the odometry pose unchanged this long stops the robot; after "
        "recover_s of zeros it tries once more, then stays stopped until the odometry moves",
        min=0.1,
        max=5.0,
    )
    recover_s: float = option(
        1.0,
        "after a driver error or frozen odometry, zeros for this long before motion resumes",
        min=0.0,
        max=30.0,
    )
    max_backoff_s: float = option(
        2.0, "longest wait between retries after driver errors", min=0.05, max=60.0
    )
    stop_decel_mps2: float = option(
        0.4,
        "the deceleration the base really stops at, for the stopping distance d(v) = v t_r + "
        "v^2 / (2 a) (robotino_rest: the drive daemon's ramp, 0.4 m/s^2; robotino_serial: its "
        "[base] stop_decel_mps2; the simulated bases: their max_accel_mps2)",
        min=0.0,
        max=5.0,
        min_exclusive=True,
    )
    stop_latency_s: float = option(
        0.05,
        "from the governor's zero to the base acting on it (the command's way and the base's "
        "own cycle), part of the reaction time t_r of the stopping distance",
        min=0.0,
        max=1.0,
    )
    obstacle_margin_m: float = option(
        0.3,
        "with the clearance ahead known (clearance_updated), forward speed is capped so the "
        "robot stops at least this far from the obstacle, measured from the base's centre "
        "(the Robotino's radius is 0.23 m)",
        min=0.0,
        max=3.0,
    )
    scaled_speed_ratio: float = option(
        0.9,
        "odometry speed below this fraction of the steady commanded speed is the "
        "scaled_speed warning (a drive daemon speed profile other than normal: medium 0.75, "
        "slow 0.5, snake 0.25)",
        min=0.2,
        max=1.0,
    )
    scaled_speed_window_s: float = option(
        1.0,
        "scaled speed: the ratio is measured over this much driving at a steady command",
        min=0.2,
        max=30.0,
    )
    scaled_speed_settle_s: float = option(
        1.0,
        "scaled speed: a command counts as steady this long after it last changed (the "
        "base's ramp has reached it: 0.4 m/s at the daemon's 0.4 m/s^2 takes 1 s)",
        min=0.0,
        max=10.0,
    )
