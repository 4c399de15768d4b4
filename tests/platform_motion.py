"""How far and how fast the platform moved, from received ``platform_pose`` messages (test helper)."""
from __future__ import annotations

import numpy as np

from rcdpr_ros.ros import conversions


def drift_and_peak_speed(messages: list, start: np.ndarray | None = None) -> tuple:
    """Largest distance (m) from ``start`` (the first pose when omitted) and largest speed (m/s).

    The speed is the finite difference of consecutive positions over their header stamps (the
    simulator's measurement times), so it does not depend on delivery jitter.
    """
    poses = np.array([conversions.pose_from_msg(m)[0] for m in messages])
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in messages])
    ref = poses[0, :2] if start is None else np.asarray(start, dtype=float)[:2]
    drift = float(np.max(np.hypot(*(poses[:, :2] - ref).T)))
    dt = np.diff(stamps)
    ok = dt > 1e-4
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    speed = float(np.max(steps[ok] / dt[ok])) if ok.any() else 0.0
    return drift, speed
