"""Parts of the tracker on small synthetic data: geometry, motion, buffer, hand-over alignment."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unitconfig import load_unit_config
from vision.tracker.frame_buffer import BufferedFrame, FrameBuffer
from vision.tracker.geometry import GroundCamera
from vision.tracker.handover import Template, align_in, extract, ncc_align
from vision.tracker.motion import (
    IntraCameraEstimator,
    MotionStep,
    Odometry,
    PoseTrack,
    SonarFilter,
    to_vehicle,
    to_work_gray,
    to_world,
)
from vision.tracker.synthetic import GroundWorld, Plant


@pytest.fixture(scope="module")
def cfg():
    return load_unit_config()


@pytest.fixture(scope="module")
def cam(cfg) -> GroundCamera:
    return GroundCamera(cfg.camera(1), scale=0.25)


@pytest.fixture(scope="module")
def world() -> GroundWorld:
    plants = [Plant(1, 60.0, 20.0, 8.0, "weed"), Plant(2, 120.0, -40.0, 6.0, "crop")]
    return GroundWorld((-200.0, 500.0), (-250.0, 250.0), 0.5, plants, seed=3)


# ---------------------------------------------------------------- geometry
def test_axes_follow_the_unit_convention(cam) -> None:
    c = cam.project(np.array([[0.0, 0.0]]))[0]
    fwd = cam.project(np.array([[10.0, 0.0]]))[0]
    left = cam.project(np.array([[0.0, 10.0]]))[0]
    # principal point (648, 483) at 324x242 (as unitconfig.camera scales it: per axis, pixel
    # centres as cv2.resize)
    sy = 242 / 966
    assert c == pytest.approx([(648 + 0.5) * 0.25 - 0.5, (483 + 0.5) * sy - 0.5], abs=0.01)
    assert fwd[1] < c[1] and fwd[0] == pytest.approx(c[0])  # forward = up the image (rows -x)
    assert left[0] < c[0] and left[1] == pytest.approx(c[1])  # left = toward u = 0 (cols -y)
    # 10 mm at 800 mm with fy = 3340 * 242 / 966 px: 10.46 px near the centre
    assert c[1] - fwd[1] == pytest.approx(10 * 3340 * sy / 800, rel=2e-3)


def test_project_unproject_round_trip_with_distortion(cfg) -> None:
    cam = GroundCamera(cfg.camera(2))
    rng = np.random.default_rng(0)
    xy = np.column_stack([rng.uniform(-500, -300, 50), rng.uniform(-150, 150, 50)])
    for h in (780.0, 800.0, 830.0):
        back = cam.unproject(cam.project(xy, h), h)
        assert np.abs(back - xy).max() < 1e-3
    assert cam.contains(cam.project(np.array([[-400.0, 0.0]])))[0]
    assert not cam.contains(cam.project(np.array([[-100.0, 0.0]])))[0]
    lo, hi = cam.ground_footprint_x_mm()
    assert lo < -400 < hi and hi - lo == pytest.approx(231, abs=5)


def test_geometry_checks_scale(cfg) -> None:
    with pytest.raises(ValueError, match="scale"):
        GroundCamera(cfg.camera(1), scale=0.0)


# ---------------------------------------------------------------- motion
@pytest.mark.parametrize("shift_mm", [(3.0, 0.0), (10.0, 1.5), (25.0, -2.0)])
def test_intra_camera_shift_recovers_known_displacement(cam, world, shift_mm) -> None:
    est = IntraCameraEstimator(cam, work_scale=1.0)
    a, _ = world.render(cam, (0.0, 0.0), 800.0)
    b, _ = world.render(cam, shift_mm, 800.0)
    vis = est.visual(to_work_gray(a, 1.0), to_work_gray(b, 1.0), 800.0)
    assert vis is not None
    # a quarter-resolution pixel is ~0.96 mm: expect a tenth of it
    assert vis[0] == pytest.approx(shift_mm[0], abs=0.1)
    assert vis[1] == pytest.approx(shift_mm[1], abs=0.1)


def test_phase_only_is_coarser_than_ecc(cam, world) -> None:
    a, _ = world.render(cam, (0.0, 0.0), 800.0, noise_sigma=0)
    b, _ = world.render(cam, (10.0, 0.0), 800.0, noise_sigma=0)
    ga, gb = to_work_gray(a, 1.0), to_work_gray(b, 1.0)
    err_phase = abs(IntraCameraEstimator(cam, 1.0, "phase").visual(ga, gb, 800.0)[0] - 10.0)
    err_ecc = abs(IntraCameraEstimator(cam, 1.0, "ecc").visual(ga, gb, 800.0)[0] - 10.0)
    assert err_ecc < err_phase


def test_scale_comes_from_the_height(cam, world) -> None:
    """Rendered 5 % lower: the same ground shift looks 5 % larger; with the right height the
    estimate is right, with the nominal height it is 5 % short."""
    est = IntraCameraEstimator(cam, work_scale=1.0)
    a, _ = world.render(cam, (0.0, 0.0), 760.0)
    b, _ = world.render(cam, (12.0, 0.0), 760.0)
    ga, gb = to_work_gray(a, 1.0), to_work_gray(b, 1.0)
    assert est.visual(ga, gb, 760.0)[0] == pytest.approx(12.0, abs=0.12)
    assert est.visual(ga, gb, 800.0)[0] == pytest.approx(12.0 * 800 / 760, abs=0.12)


def test_fusion_falls_back_to_odometry_on_blank_images(cam) -> None:
    est = IntraCameraEstimator(cam, work_scale=1.0)
    blank = np.full((cam.height_px, cam.width_px), 128, np.float32)
    step = est.step(0, 50_000_000, blank, blank, 800.0, odometry_dx_mm=9.0)
    assert step.source == "odometry" and step.dx_mm == pytest.approx(9.0)
    none = est.step(0, 50_000_000, blank, blank, 800.0, odometry_dx_mm=None)
    assert none.source == "none"


def test_fusion_rejects_a_visual_step_far_from_odometry(cam, world) -> None:
    est = IntraCameraEstimator(cam, work_scale=1.0)
    a, _ = world.render(cam, (0.0, 0.0), 800.0)
    b, _ = world.render(cam, (10.0, 0.0), 800.0)
    ga, gb = to_work_gray(a, 1.0), to_work_gray(b, 1.0)
    fused = est.step(0, 1, ga, gb, 800.0, odometry_dx_mm=10.3)
    assert fused.source == "fused" and fused.dx_mm == pytest.approx(10.0, abs=0.15)
    far = est.step(0, 1, ga, gb, 800.0, odometry_dx_mm=30.0)
    assert far.source == "odometry" and est.rejected == 1


def test_odometry_slip_is_learnt_from_visual_steps(cam, world) -> None:
    est = IntraCameraEstimator(cam, work_scale=1.0)
    frames = [to_work_gray(world.render(cam, (8.0 * k, 0.0), 800.0)[0], 1.0) for k in range(8)]
    for k in range(1, 8):
        est.step(k - 1, k, frames[k - 1], frames[k], 800.0, odometry_dx_mm=8.0 * 1.05)
    assert est.odometry_scale == pytest.approx(1 / 1.05, abs=0.01)


def test_sonar_filter_averages_noise_without_start_transient() -> None:
    f = SonarFilter(800.0, offset_mm=12.0, gain=0.05)
    rng = np.random.default_rng(1)
    for _ in range(200):
        h = f.add(812.0 + 790.0 - 800.0 + rng.normal(0, 10.0))
    assert h == pytest.approx(790.0, abs=3.0)
    assert f.add(float("nan")) == h


def test_odometry_interpolates() -> None:
    o = Odometry()
    o.add(0, 0.0)
    o.add(100, 10.0)
    o.add(200, 30.0)
    assert o.displacement(50, 150) == pytest.approx(15.0)
    assert o.distance_at(10_000) is None


def test_pose_track_fuses_two_cameras_and_interpolates() -> None:
    p = PoseTrack()
    p.start(0)
    ms = 1_000_000
    p.add(MotionStep(0, 100 * ms, 10.0, 0.0, 1.0, 1.0, "visual"))
    # a second camera, same interval (its trigger 30 us late)
    p.add(MotionStep(30_000, 100 * ms + 30_000, 12.0, 0.0, 1.0, 1.0, "visual"))
    assert p.pose_at(100 * ms) == pytest.approx((11.0, 0.0, 0.0))
    p.add(MotionStep(100 * ms, 200 * ms, 10.0, 2.0, 1.0, 1.0, "visual"))
    assert p.pose_at(150 * ms) == pytest.approx((16.0, 1.0, 0.0))
    assert p.velocity_mps() == pytest.approx((21.0 / 200, 2.0 / 200))


def test_pose_track_sees_yaw_from_cameras_apart_along_x() -> None:
    """The vehicle turns by 1 mrad and moves 10 mm forward: the camera at x = -800 mm sees an
    extra 0.8 mm of lateral motion; the yaw comes out of the two cameras' steps."""
    p = PoseTrack()
    p.start(0)
    p.add(MotionStep(0, 50_000_000, 10.0, 0.0, 0.01, 0.01, "visual", cam_x_mm=0.0))
    p.add(MotionStep(0, 50_000_000, 10.0, -0.8, 0.01, 0.01, "visual", cam_x_mm=-800.0))
    x, y, yaw = p.pose_at(50_000_000)
    assert yaw == pytest.approx(1e-3, rel=0.02)
    assert (x, y) == pytest.approx((10.0, 0.0), abs=0.02)
    # a ground point 1000 mm behind the vehicle origin, seen from the new pose
    pose = p.pose_at(50_000_000)
    xv, yv = to_vehicle(pose, -1000.0, 0.0)
    assert yv == pytest.approx(1.0, abs=0.03)  # it swung to the left by 1 mrad * 1 m
    assert to_world(pose, float(xv), float(yv)) == pytest.approx((-1000.0, 0.0))


# ---------------------------------------------------------------- frame buffer
def test_frame_buffer_lookup_and_span() -> None:
    fb = FrameBuffer(span_s=0.2)
    for k in range(10):
        fb.add(BufferedFrame(1, k, k * 50_000_000, (float(k), 0.0), 800.0))
    assert fb.lookup(1, 9 * 50_000_000).frame_id == 9
    assert fb.lookup(1, 7 * 50_000_000 + 400_000, tolerance_ns=1_000_000).frame_id == 7
    assert fb.lookup(1, 7 * 50_000_000 + 400_000) is None  # exact time asked
    assert fb.lookup(1, 2 * 50_000_000) is None  # older than the span
    assert fb.lookup(2, 0) is None
    with pytest.raises(ValueError, match="not after"):
        fb.add(BufferedFrame(1, 99, 0, (0.0, 0.0), 800.0))


# ---------------------------------------------------------------- hand-over alignment
def test_ncc_alignment_is_robust_to_gain_and_offset(cfg, world) -> None:
    cam1 = GroundCamera(cfg.camera(1), scale=0.5)
    cam2 = GroundCamera(cfg.camera(2), scale=0.5)
    plant = world.plants[0]
    # camera 1 sees the plant, then the vehicle drives 400 mm + 3 mm: camera 2 sees it, darker
    # and with an offset, 3 mm (about 6 px at half scale) away from the naive prediction.
    img1, _ = world.render(cam1, (0.0, 0.0), 800.0)
    img2, _ = world.render(cam2, (403.0, 0.0), 800.0, gain=0.6, offset=30.0)
    p1 = cam1.project(np.array([[plant.x_mm, plant.y_mm]]))[0]
    tmpl = Template(1, 0, extract(img1[:, :, 1].astype(np.float32), tuple(p1), 40), tuple(p1))
    predicted = cam2.project(np.array([[plant.x_mm - 400.0, plant.y_mm]]))[0]
    truth = cam2.project(np.array([[plant.x_mm - 403.0, plant.y_mm]]))[0]
    res = align_in(img2[:, :, 1].astype(np.float32), tmpl, tuple(predicted), 16, 0.6)
    assert res is not None and res.accepted and res.score > 0.8
    assert np.hypot(*(np.array(res.measured_px) - truth)) < 0.5
    assert np.hypot(*(predicted - truth)) > 5


def test_ncc_rejects_unrelated_ground(world, cfg) -> None:
    cam = GroundCamera(cfg.camera(1), scale=0.5)
    img, _ = world.render(cam, (0.0, 0.0), 800.0)
    other, _ = world.render(cam, (300.0, 100.0), 800.0)
    g, o = img[:, :, 1].astype(np.float32), other[:, :, 1].astype(np.float32)
    tmpl = Template(1, 0, extract(g, (100.0, 100.0), 32), (100.0, 100.0))
    res = align_in(o, tmpl, (100.0, 100.0), 8, 0.6)
    assert res is not None and not res.accepted


def test_ncc_subpixel_offset_and_window_checks() -> None:
    rng = np.random.default_rng(5)
    base = cv2_blur(rng.standard_normal((120, 120)).astype(np.float32))
    tmpl = extract(base, (60.0, 60.0), 24)
    du, dv, score = ncc_align(tmpl, extract(base, (57.6, 61.3), 48))
    assert (du, dv) == pytest.approx((2.4, -1.3), abs=0.15) and score > 0.95
    with pytest.raises(ValueError, match="larger than the window"):
        ncc_align(np.zeros((30, 30), np.float32), np.zeros((20, 20), np.float32))
    assert extract(base, (5.0, 5.0), 24) is None


def cv2_blur(a: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.GaussianBlur(a, (0, 0), 2.0)


def test_velocity_ignores_the_provisional_pose_of_an_incomplete_interval() -> None:
    """The vehicle yaws at a constant rate (1 mrad per 10 mm step) with no sideways motion at the
    origin: camera 1 (x = 0) sees no lateral motion, camera 3 (x = -800) sees 0.8 mm per step.
    When a new interval has so far been measured by camera 3 alone, its share of the yaw reads as
    a sideways step; the velocity handed to predictive control must end at the last interval both
    cameras measured (the demo extrapolated that spurious 0.8 mm / 50 ms = 0.016 m/s over seconds
    and put weeds up to two lanes off)."""
    ms = 1_000_000
    p = PoseTrack()
    p.start(0)
    for k in range(4):
        t0, t1 = k * 50 * ms, (k + 1) * 50 * ms
        p.add(MotionStep(t0, t1, 10.0, 0.0, 0.01, 0.01, "visual", cam_x_mm=0.0))
        p.add(MotionStep(t0, t1, 10.0, -0.8, 0.01, 0.01, "visual", cam_x_mm=-800.0))
    vx, vy = p.velocity_mps(window_s=0.1, complete_only=True)
    assert (vx, vy) == pytest.approx((0.2, 0.0), abs=2e-3)
    # camera 3 of the next interval arrives first
    p.add(MotionStep(200 * ms, 250 * ms, 10.0, -0.8, 0.01, 0.01, "visual", cam_x_mm=-800.0))
    _, vy_raw = p.velocity_mps(window_s=0.04)
    assert abs(vy_raw) > 0.01  # the provisional pose: the yaw read as a sideways step
    vx, vy = p.velocity_mps(window_s=0.04, complete_only=True)
    assert (vx, vy) == pytest.approx((0.2, 0.0), abs=2e-3)
    # camera 1 completes the interval: the newest pose counts again
    p.add(MotionStep(200 * ms, 250 * ms, 10.0, 0.0, 0.01, 0.01, "visual", cam_x_mm=0.0))
    assert p.velocity_mps(window_s=0.04, complete_only=True) == pytest.approx(
        p.velocity_mps(window_s=0.04)
    )
    assert p.velocity_mps(window_s=0.04, complete_only=True)[1] == pytest.approx(0.0, abs=2e-3)


def test_pose_track_gives_the_yaw_rate_and_no_sideways_speed_on_a_constant_turn() -> None:
    """A constant-rate turn (0.25 m/s, 50 mrad/s, no sideslip) measured by cameras at x = 0 and
    x = -800 mm: the yaw rate comes out of the pose track, and the velocity has no sideways part
    (the displacement over the window in the frame at the window's end read one of
    v_x * yaw_rate * window / 2 = 0.9 mm/s, extrapolated over the metre to the tools). With the
    default zero-mean yaw prior (2 mrad per step) the yaw change comes out 0.8 % short."""
    ms = 1_000_000
    v_mm_ms, w_rad_ms, step_ms = 0.25, 5e-5, 50.0
    dth = w_rad_ms * step_ms
    chord = 2 * v_mm_ms / w_rad_ms * math.sin(dth / 2)  # the arc's chord, in the start frame
    dx, dy = chord * math.cos(dth / 2), chord * math.sin(dth / 2)

    def step(t0: int, t1: int, cam_x: float) -> MotionStep:
        return MotionStep(t0, t1, dx, dy + dth * cam_x, 0.01, 0.01, "visual", cam_x_mm=cam_x)

    for prior, yaw_tol, vy_tol in ((1.0, 1e-4, 2e-6), (2e-3, 0.02, 3e-4)):
        p = PoseTrack(yaw_sigma_rad=prior)
        p.start(0)
        for k in range(8):
            t0, t1 = int(k * step_ms * ms), int((k + 1) * step_ms * ms)
            p.add(step(t0, t1, 0.0))
            p.add(step(t0, t1, -800.0))
        yaw_rate = p.yaw_rate_rad_s(window_s=0.15, complete_only=True)
        assert yaw_rate == pytest.approx(0.05, rel=yaw_tol)
        vx, vy = p.velocity_mps(window_s=0.15, complete_only=True)
        assert vx == pytest.approx(0.25, rel=1e-4)
        assert vy == pytest.approx(0.0, abs=vy_tol)
        # camera 3 of the next interval first: the provisional pose is not used for the yaw rate
        p.add(step(400 * ms, 450 * ms, -800.0))
        assert p.yaw_rate_rad_s(window_s=0.15, complete_only=True) == yaw_rate


def _wobble_track(t_end_ms: float, step_ms: float = 50.0) -> tuple[PoseTrack, float]:
    """A pose track of a 1 m/s pass with a 0.9 Hz steering wobble of the heading (yaw rate
    amplitude 85 mrad/s, ~60 mrad/s RMS: the simulator's at 1 m/s), measured by cameras at
    x = 0 and -800 mm; returns it and the true yaw rate at ``t_end_ms``, rad/s."""
    ms = 1_000_000
    f_hz, amp_rad = 0.9, 0.085 / (2 * math.pi * 0.9)

    def heading(t_ms: float) -> float:
        return amp_rad * math.sin(2 * math.pi * f_hz * t_ms / 1000.0)

    p = PoseTrack(yaw_sigma_rad=1.0)
    p.start(0)
    n = round(t_end_ms / step_ms)
    for k in range(n):
        t0, t1 = k * step_ms, (k + 1) * step_ms
        dth = heading(t1) - heading(t0)
        for cam_x in (0.0, -800.0):
            p.add(MotionStep(int(t0 * ms), int(t1 * ms), step_ms, dth * cam_x, 0.01, 0.01,
                             "visual", cam_x_mm=cam_x))  # fmt: skip
    true_rate = amp_rad * 2 * math.pi * f_hz * math.cos(2 * math.pi * f_hz * n * step_ms / 1000.0)
    return p, true_rate


def test_yaw_rate_fit_at_the_newest_pose_follows_a_steering_wobble() -> None:
    """The window mean over 0.15 s is the rate 75 ms ago: against a 0.9 Hz wobble at 1 m/s it
    was off by 35-38 mrad/s RMS on the simulator (of ~60; 24 mrad/s here, without noise). A
    parabola fitted to the last 0.2 s of headings, differentiated at the newest pose (the
    tracker's estimate), must be off by less than a third of that (7 mrad/s: the parabola's
    bias against the sinusoid); a line fitted over the window is a mean rate (no better)."""
    err_mean, err_fit, err_line = [], [], []
    for t_end in range(600, 3000, 50):
        p, true_rate = _wobble_track(float(t_end))
        err_mean.append(p.yaw_rate_rad_s(window_s=0.15, complete_only=True) - true_rate)
        err_fit.append(p.yaw_rate_fit_rad_s(window_s=0.2, complete_only=True) - true_rate)
        err_line.append(p.yaw_rate_fit_rad_s(0.25, complete_only=True, degree=1) - true_rate)

    def rms(a: list[float]) -> float:
        return float(np.sqrt(np.mean(np.square(a))))

    assert rms(err_mean) > 0.02  # the lag of the mean
    assert rms(err_fit) < rms(err_mean) / 3
    assert rms(err_fit) < 0.008
    assert rms(err_line) > rms(err_mean) / 2


def test_yaw_rate_fit_is_exact_on_a_constant_turn_and_degrades_gracefully() -> None:
    ms = 1_000_000
    p = PoseTrack(yaw_sigma_rad=1.0)
    assert p.yaw_rate_fit_rad_s() == 0.0  # no history
    p.start(0)
    for k in range(10):  # 20 mrad/s: 1 mrad per 50 ms step
        for cam_x in (0.0, -800.0):
            p.add(MotionStep(k * 50 * ms, (k + 1) * 50 * ms, 10.0, 1e-3 * cam_x, 0.01, 0.01,
                             "visual", cam_x_mm=cam_x))  # fmt: skip
        # two poses: their difference; three: a line; four and more: the parabola
        assert p.yaw_rate_fit_rad_s(window_s=0.25) == pytest.approx(0.02, rel=1e-6)
        assert p.yaw_rate_fit_rad_s(window_s=0.25, degree=1) == pytest.approx(0.02, rel=1e-6)
    with pytest.raises(ValueError, match="degree"):
        p.yaw_rate_fit_rad_s(degree=3)
