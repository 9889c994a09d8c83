"""Forward safety controller of the paper's first navigation experiment (no ROS).

The robot is driven straight ahead at a constant speed (0.1 m/s in the paper) and stops when
obstacle points of the semantic voxel map fall inside a box in front of it. Leaves that the map
judges traversable are not in the obstacle cloud, so the robot drives through them; stems, posts
and walls are, so it stops before them.

Fail-safe rules: the robot is also held when the newest obstacle cloud is older than
``cloud_timeout`` (perception stalled or killed), when no cloud has arrived yet, or when the
cloud cannot be transformed into ``base_link`` (tf missing). After any stop the robot resumes
only once the box has been clear, with fresh data, for ``holdoff`` seconds without a break.

All coordinates are in ``base_link`` (REP-103: x forward, y left, z up, metres); times are in
seconds on one clock (sim time or wall time, whichever the caller uses).
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

#: Controller states (``Command.state``).
DRIVING = "driving"  # box clear for at least the hold-off time: drive forward
OBSTACLE = "obstacle"  # at least min_points obstacle points in the box
HOLDOFF = "holdoff"  # box clear, waiting for the hold-off time to pass
STALE_CLOUD = "stale_cloud"  # newest cloud older than cloud_timeout (or stamped in the future)
NO_CLOUD = "no_cloud"  # no cloud received yet
NO_TF = "no_tf"  # cloud could not be transformed into base_link

#: States in which the robot is held (zero command).
BLOCKED_STATES = (OBSTACLE, HOLDOFF, STALE_CLOUD, NO_CLOUD, NO_TF)


@dataclass
class SafetyConfig:
    """Parameters of :class:`SafetyController` (the ``safety`` mapping of ``config/safety_controller.yaml``)."""

    speed: float = 0.1  # forward speed while driving [m/s]
    x_min: float = 0.2  # box, base_link x from [m] (just behind the body's front edge at 0.3 m)
    x_max: float = 0.8  # box, base_link x to [m] (0.5 m ahead of the front edge)
    y_min: float = -0.3  # box, base_link y from [m] (right; body half width 0.25 m + margin)
    y_max: float = 0.3  # box, base_link y to [m] (left)
    z_min: float = 0.1  # box, base_link z from [m]; the ground (voxel centroids near 0) lies below it
    z_max: float = 1.0  # box, base_link z to [m] (above the robot's highest part, the camera at 0.7 m)
    min_points: int = 3  # obstacle points in the box that block the robot [-]
    cloud_timeout: float = 0.5  # newest cloud older than this -> fail-safe stop [s]
    holdoff: float = 1.0  # box must be clear this long before the robot resumes [s]

    def validate(self) -> None:
        """Raise ValueError naming the first inconsistent parameter."""
        if not (self.x_min < self.x_max and self.y_min < self.y_max and self.z_min < self.z_max):
            raise ValueError(
                "safety box must have x_min < x_max, y_min < y_max, z_min < z_max; got "
                f"x [{self.x_min:g}, {self.x_max:g}], y [{self.y_min:g}, {self.y_max:g}], z [{self.z_min:g}, {self.z_max:g}]"
            )
        if self.min_points < 1:
            raise ValueError(f"min_points must be >= 1, got {self.min_points}")
        if self.cloud_timeout <= 0:
            raise ValueError(f"cloud_timeout must be > 0 s, got {self.cloud_timeout:g}")
        if self.holdoff < 0:
            raise ValueError(f"holdoff must be >= 0 s, got {self.holdoff:g}")
        if self.speed < 0:
            raise ValueError(f"speed must be >= 0 m/s (the controller only drives forward), got {self.speed:g}")


@dataclass
class Command:
    """One control decision.

    ``v`` [m/s] forward and ``w`` [rad/s] yaw rate in base_link; ``state`` one of the module's
    state constants; ``reason`` a human-readable explanation; ``points_in_box`` the obstacle
    points counted in the box (-1 when no valid cloud was tested); ``nearest_x`` the smallest
    base_link x [m] of those points (``inf`` when none).
    """

    v: float
    w: float
    state: str
    reason: str
    points_in_box: int = -1
    nearest_x: float = float("inf")

    @property
    def blocked(self) -> bool:
        return self.state in BLOCKED_STATES

    def to_dict(self) -> dict:
        return {
            "v": self.v,
            "w": self.w,
            "state": self.state,
            "reason": self.reason,
            "points_in_box": self.points_in_box,
            "nearest_x": None if not np.isfinite(self.nearest_x) else round(float(self.nearest_x), 4),
        }


def points_in_box(points_base: np.ndarray, config: SafetyConfig) -> np.ndarray:
    """(N,) bool mask of the (N, 3) base_link points [m] inside the safety box (NaN/Inf -> False)."""
    p = np.asarray(points_base)
    if p.ndim != 2 or p.shape[1] < 3:
        raise ValueError(f"points_base must have shape (N, 3), got {p.shape}")
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    # Comparisons with NaN are False, so invalid points never count.
    return (x >= config.x_min) & (x <= config.x_max) & (y >= config.y_min) & (y <= config.y_max) & (z >= config.z_min) & (z <= config.z_max)


class SafetyController:
    """Constant-speed forward driving with an obstacle box, a data watchdog and a hold-off.

    Call :meth:`update` at a fixed rate (also when no new cloud arrived: that is what makes the
    watchdog work). Start state: held (``no_cloud``).
    """

    def __init__(self, config: Optional[SafetyConfig] = None):
        self.config = config or SafetyConfig()
        self.config.validate()
        self.reset()

    def reset(self) -> None:
        """Forget the history: the robot is held until the box has been clear for the hold-off."""
        self._driving = False
        self._clear_since: Optional[float] = None
        self._last_now: Optional[float] = None

    def _held(self, state: str, reason: str, n: int = -1, nearest: float = float("inf")) -> Command:
        self._driving = False
        self._clear_since = None
        return Command(0.0, 0.0, state, reason, n, nearest)

    def update(self, now: float, points_base: Optional[np.ndarray], cloud_stamp: Optional[float], tf_ok: bool = True) -> Command:
        """Decide the command at time ``now`` [s].

        ``points_base``: (N, 3) float obstacle points of the newest cloud in base_link [m], or
        None when there is none (or it could not be transformed). ``cloud_stamp``: that cloud's
        stamp [s], None before the first cloud. ``tf_ok``: False when the transform into
        base_link failed.
        """
        cfg = self.config
        if self._last_now is not None and now < self._last_now:
            self.reset()  # the clock jumped backwards (simulation reset, bag loop)
        self._last_now = now

        if cloud_stamp is None:
            return self._held(NO_CLOUD, "no obstacle cloud received yet")
        age = now - cloud_stamp
        if age > cfg.cloud_timeout:
            return self._held(STALE_CLOUD, f"stale cloud: {age:.2f} s old (timeout {cfg.cloud_timeout:.2f} s)")
        if age < -cfg.cloud_timeout:
            return self._held(STALE_CLOUD, f"cloud stamped {-age:.2f} s in the future: clocks disagree")
        if not tf_ok or points_base is None:
            return self._held(NO_TF, "no tf: cloud could not be transformed into base_link")

        inside = points_in_box(points_base, cfg)
        n = int(np.count_nonzero(inside))
        nearest = float(np.min(np.asarray(points_base)[inside, 0])) if n else float("inf")
        if n >= cfg.min_points:
            return self._held(OBSTACLE, f"obstacle: {n} points in box, nearest {nearest:.2f} m", n, nearest)

        if self._driving:
            return Command(cfg.speed, 0.0, DRIVING, f"path clear ({n} points in box)", n, nearest)
        if self._clear_since is None:
            self._clear_since = now
        clear_for = now - self._clear_since
        if clear_for >= cfg.holdoff:
            self._driving = True
            return Command(cfg.speed, 0.0, DRIVING, f"path clear for {clear_for:.1f} s: driving", n, nearest)
        return Command(0.0, 0.0, HOLDOFF, f"hold-off: clear for {clear_for:.1f} of {cfg.holdoff:.1f} s", n, nearest)
