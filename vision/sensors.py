"""The unit's sensors that come with each frame into the tracker: the sonar's height under the
camera and the wheel odometry (``frame.sensors`` of a camera source: live, recorded or
simulated)."""

from __future__ import annotations

from typing import Any


def feed_sensors(tracker: Any, frame: Any, last_odometry_t: list[int]) -> None:
    """Sonar and odometry of a frame (``frame.sensors``: ``sonar_mm``, ``odometry_mm``) into the
    tracker; an odometry reading no newer than ``last_odometry_t[0]`` (ns, updated here) is
    skipped, so the cameras' copies of one reading are taken once."""
    sensors = getattr(frame, "sensors", None) or {}
    if "sonar_mm" in sensors:
        tracker.add_sonar(frame.camera_id, float(sensors["sonar_mm"]))
    if "odometry_mm" in sensors and frame.t_exposure_ns > last_odometry_t[0]:
        tracker.add_odometry(frame.t_exposure_ns, float(sensors["odometry_mm"]))
        last_odometry_t[0] = frame.t_exposure_ns
