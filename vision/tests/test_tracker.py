"""The object updater on synthetic frames: late labels, merging, Bayes finalisation, rejections."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest

from unitconfig import load_unit_config
from vision.detection import Detection, FrameDetections
from vision.tracker import Tracker, TrackerConfig
from vision.tracker.synthetic import GroundWorld, Plant

SCALE = 0.25
STEP_MM = 10.0
DT_NS = 50_000_000


@pytest.fixture(scope="module")
def cfg():
    return load_unit_config()


@pytest.fixture(scope="module")
def world() -> GroundWorld:
    plants = [
        Plant(1, 60.0, 20.0, 6.0, "weed"),
        Plant(2, 40.0, -70.0, 6.0, "crop"),
    ]
    return GroundWorld((-900.0, 700.0), (-250.0, 250.0), 0.5, plants, seed=7)


class Run:
    """Drive a tracker (camera 1 only unless told) at 10 mm per 50 ms frame."""

    def __init__(self, cfg, world, cameras=(1,)) -> None:
        self.tracker = Tracker(cfg, TrackerConfig(work_scale=1.0), camera_scale=SCALE)
        self.world = world
        self.cameras = cameras
        self.k = -1

    def t(self, k: int) -> int:
        return 1_000_000_000 + k * DT_NS

    def pose(self, k: int) -> tuple[float, float]:
        return (k * STEP_MM, 0.0)

    def frame(self) -> int:
        self.k += 1
        tr = self.tracker
        tr.add_odometry(self.t(self.k), self.k * STEP_MM)
        for cid in self.cameras:
            tr.add_sonar(cid, 800.0)
            img, _ = self.world.render(tr.cameras[cid], self.pose(self.k), 800.0, noise_sigma=1.0)
            tr.add_frame(cid, self.k, self.t(self.k), img)
        return self.k

    def detections(self, k: int, labels: dict[int, str] | None = None) -> FrameDetections:
        cam = self.tracker.cameras[1]
        truth = self.world.truth_px(cam, self.pose(k), 800.0)
        dets = []
        for pid, (u, v) in truth.items():
            plant = next(p for p in self.world.plants if p.plant_id == pid)
            label = (labels or {}).get(pid, plant.kind)
            dets.append(Detection((u, v), (int(u) - 3, int(v) - 3, 6, 6), 30, label, 0.9,
                                  self.t(k), k, 1, area_mm2=113.0))  # fmt: skip
        return FrameDetections(1, k, self.t(k), tuple(dets), (cam.width_px, cam.height_px))


def test_late_label_applies_to_the_frame_it_was_computed_on(cfg, world) -> None:
    run = Run(cfg, world)
    for _ in range(9):
        run.frame()
    # The labels of frame 2 arrive now, at frame 8: 60 mm of travel later.
    ids = run.tracker.add_detections(run.detections(2))
    assert len(ids) == 2 and None not in ids
    obj = run.tracker.objects[ids[0]]
    plant = world.plants[0]
    assert np.hypot(obj.x_w_mm - plant.x_mm, obj.y_w_mm - plant.y_mm) < 0.5
    # Propagated to the present: its predicted pixel in frame 8 is on the plant.
    pred = run.tracker.predicted_px(1, run.t(8))[ids[0]]
    truth = world.truth_px(run.tracker.cameras[1], run.pose(8), 800.0)[1]
    assert np.hypot(pred[0] - truth[0], pred[1] - truth[1]) < 0.6  # quarter-size pixels
    # in the vehicle frame at frame 8 the plant is 80 mm behind where it was detected
    x8, _ = run.tracker.vehicle_position(obj, run.t(8))
    assert x8 == pytest.approx(plant.x_mm - 80.0, abs=0.5)


def test_duplicates_merge_and_labels_accumulate(cfg, world) -> None:
    run = Run(cfg, world)
    for _ in range(6):
        run.frame()
    for k in (1, 2, 3, 4):
        run.tracker.add_detections(run.detections(k, labels={1: "crop" if k == 3 else "weed"}))
    assert len(run.tracker.objects) == 2
    weed = next(o for o in run.tracker.objects.values() if o.y_w_mm > 0)
    assert weed.n_detections == 4
    assert (weed.belief.n_weed_labels, weed.belief.n_crop_labels) == (3, 1)
    assert weed.p_weed == pytest.approx(8**3 * (2 / 9) / (1 + 8**3 * (2 / 9)))
    assert run.tracker.counters.merged == 6


def test_bayes_finalises_when_the_object_left_camera_1(cfg, world) -> None:
    run = Run(cfg, world)
    events = []
    for _ in range(30):
        k = run.frame()
        if k >= 3:  # labels delayed by 3 frames
            run.tracker.add_detections(run.detections(k - 3))
        events.append(run.tracker.update(run.t(k)))
    weeds = [i for e in events for i in e.weeds]
    crops = [i for e in events for i in e.crops]
    assert len(weeds) == 1 and len(crops) == 1
    assert crops[0] not in run.tracker.objects  # crops are not tracked any more ...
    [zone] = run.tracker.crop_zones()  # ... but remembered, so that no tool touches them
    crop_plant = world.plants[1]
    assert zone.x_mm == pytest.approx(crop_plant.x_mm - 29 * STEP_MM, abs=1.0)
    assert zone.y_mm == pytest.approx(crop_plant.y_mm, abs=1.0)
    # the radius comes from the detection's box (6 px here: 6 * 0.958 mm / 2)
    assert zone.radius_mm == pytest.approx(6 * run.tracker.cameras[1].mm_per_px() / 2, rel=0.02)
    w = run.tracker.objects[weeds[0]]
    assert w.status == "weed" and w.t_left_detection_ns is not None
    [state] = run.tracker.weed_states()
    assert state.object_id == w.id
    assert state.x_mm == pytest.approx(world.plants[0].x_mm - 29 * STEP_MM, abs=1.0)
    assert run.tracker.velocity().vx_mps == pytest.approx(0.2, rel=0.02)


def test_bad_results_are_rejected_and_logged(cfg, world, caplog) -> None:
    run = Run(cfg, world)
    for _ in range(3):
        run.frame()
    caplog.set_level(logging.WARNING)
    old = FrameDetections(1, 99, 5, (), (324, 242))  # never buffered
    assert run.tracker.add_detections(old) == []
    other = FrameDetections(2, 1, run.t(1), (), (324, 242))
    assert run.tracker.add_detections(other) == []
    fd = run.detections(1, labels={1: "soil"})
    ids = run.tracker.add_detections(fd)  # aligned with the detections: None where rejected
    assert ids[0] is None and ids[1] is not None
    assert run.tracker.counters.rejected_results == 2
    assert run.tracker.counters.rejected_detections == 1
    assert "not in the buffer" in caplog.text and "'soil'" in caplog.text
    with pytest.raises(ValueError, match="expected 324x242"):
        run.tracker.add_frame(1, 50, run.t(50), np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(ValueError, match="config"):
        Tracker(cfg, config={"work_scale": 1})  # type: ignore[arg-type]


def test_handover_corrects_drift_into_camera_2(cfg, world) -> None:
    """A shift estimator that never succeeds (the ``method`` plug point) leaves the odometry,
    which over-reads by 5 %: the prediction drifts by ~20 mm over the 400 mm to camera 2, and the
    NCC hand-over (camera 2 is 30 % brighter) puts the object back on the plant."""
    run = Run(cfg, world, cameras=(1, 2))
    run.tracker = Tracker(
        cfg, TrackerConfig(work_scale=1.0, search_radius_mm=30.0),
        method=lambda a, b: (0.0, 0.0, 0.0), camera_scale=SCALE,
    )  # fmt: skip
    tr = run.tracker
    for k in range(60):
        t = run.t(k)
        tr.add_odometry(t, k * STEP_MM * 1.05)
        for cid in (1, 2):
            tr.add_sonar(cid, 800.0)
            img, _ = world.render(tr.cameras[cid], run.pose(k), 800.0, gain=1.3 if cid == 2 else 1)
            tr.add_frame(cid, k, t, img)
        if k == 4:
            tr.add_detections(run.detections(2))
    assert tr.counters.visual_steps == 0
    ok = [e for e in tr.handover_log if e.accepted]
    assert len(ok) == 2, "both plants handed over"
    for e in ok:
        obj_truth = world.plants[0] if e.object_id == 1 else world.plants[1]
        x_vehicle = obj_truth.x_mm - run.pose((e.t_ns - run.t(0)) // DT_NS)[0]
        truth = tr.cameras[2].project(np.array([[x_vehicle, obj_truth.y_mm]]))[0]
        err_before = np.hypot(*(np.array(e.predicted_px) - truth))
        err_after = np.hypot(*(np.array(e.measured_px) - truth))
        assert err_before > 10.0  # quarter-size px (~1 mm each): the drift
        assert err_after < 1.0
        assert tr.objects[e.object_id].camera_id == 2


def test_tracker_table_of_the_unit_file(cfg) -> None:
    from pathlib import Path

    from unitconfig import DEFAULT_CONFIG_PATH, ConfigError, parse_unit_config

    assert cfg.section("tracker", TrackerConfig) == TrackerConfig()  # the file states the defaults
    text = DEFAULT_CONFIG_PATH.read_text(encoding="utf-8").replace("min_ncc = 0.6", "min_ncc = 1.5")
    bad = parse_unit_config(text, Path("unit.toml"))
    with pytest.raises(ConfigError, match=r"unit.toml:\d+: tracker.min_ncc"):
        bad.section("tracker", TrackerConfig)


def test_a_box_cut_by_a_side_edge_creates_an_object_one_cut_by_the_top_does_not(cfg, world) -> None:
    """Rows run along the driving direction: a box at the top (or bottom) edge is a plant entering
    (leaving) the image, seen whole a few frames later, so it creates nothing. A box at a side edge
    is a plant reaching out of the camera's width, which no frame shows whole: skipping it, as the
    tracker did, left every weed within a few cm of the edge of the view untreated (8 of the 14
    large weeds of the demo's pass)."""
    run = Run(cfg, world)
    for _ in range(3):
        run.frame()
    cam = run.tracker.cameras[1]
    t = run.t(2)

    def det(box: tuple[int, int, int, int]) -> Detection:
        u, v = box[0] + box[2] / 2, box[1] + box[3] / 2
        return Detection((u, v), box, 30, "weed", 0.9, t, 2, 1, area_mm2=113.0)

    top = det((150, 0, 12, 10))  # cut by the top edge (v = 0)
    left = det((0, 120, 10, 12))  # cut by the left edge (u = 0)
    right = det((cam.width_px - 10, 60, 10, 12))  # cut by the right edge
    fd = FrameDetections(1, 2, t, (top, left, right), (cam.width_px, cam.height_px))
    ids = run.tracker.add_detections(fd)
    assert ids[0] is None and run.tracker.counters.border_skipped == 1
    assert ids[1] is not None and ids[2] is not None and ids[1] != ids[2]
    assert run.tracker.counters.created == 2


def test_a_plant_never_seen_whole_is_placed_between_its_own_edges(cfg, world) -> None:
    """A plant longer than camera 1 shows in one delivered frame (large plants at speed: at
    1 m/s a frame every 50 mm) is cut by the top edge while entering and by the bottom edge while
    leaving, never whole: waiting for a full view left it untracked ("no track ... image border",
    6 weeds of 111 on a 10.5 m pass at 1 m/s) and a crop so seen unprotected. Its rear edge is
    its own while it enters, its front edge while it leaves: the object is placed midway, with
    the labels of both views; a leaving view with no entering one still makes nothing."""
    run = Run(cfg, world)
    for _ in range(23):
        run.frame()
    tr = run.tracker
    cam = tr.cameras[1]
    h = cam.height_px
    step_px = STEP_MM / cam.mm_per_px(800.0)

    def det(k: int, box: tuple[int, int, int, int], label: str = "weed") -> FrameDetections:
        u, v = box[0] + box[2] / 2, box[1] + box[3] / 2
        d = Detection((u, v), box, 400, label, 0.9, run.t(k), k, 1, area_mm2=900.0)
        return FrameDetections(1, k, run.t(k), (d,), (cam.width_px, h))

    # a plant 250 px long at u = 60..100 (clear of camera-1 plants): rows -150..100 at frame 2
    front0, rear0 = -150.0, 100.0
    assert tr.add_detections(det(2, (60, 0, 40, int(rear0)))) == [None]  # entering
    k = 22
    front_k = round(front0 + step_px * (k - 2))
    assert 0 < front_k and rear0 + step_px * (k - 2) > h  # cut by the bottom edge only
    ids = tr.add_detections(det(k, (60, front_k, 40, h - front_k)))
    assert ids[0] is not None and tr.counters.created_from_cut_views == 1
    obj = tr.objects[ids[0]]
    pose2, pose_k = tr.pose.pose_at(run.t(2)), tr.pose.pose_at(run.t(k))
    from vision.tracker.motion import to_world

    g_rear = cam.unproject(np.array([[80.0, rear0]]), 800.0)[0]
    g_front = cam.unproject(np.array([[80.0, float(front_k)]]), 800.0)[0]
    x_rear = to_world(pose2, float(g_rear[0]), float(g_rear[1]))[0]
    x_front = to_world(pose_k, float(g_front[0]), float(g_front[1]))[0]
    assert obj.x_w_mm == pytest.approx(0.5 * (x_rear + x_front), abs=0.5)
    assert len(obj.belief.frame_ids) == 2  # the entering view's label counts too
    # a leaving view without any entering view of its plant makes no object
    ids = tr.add_detections(det(k, (200, front_k, 40, h - front_k)))
    assert ids == [None] and tr.counters.created_from_cut_views == 1


def test_a_detection_with_a_stem_places_the_object_at_the_stem(cfg, world) -> None:
    # The detections' centroids are the visible leaves' (here 12 mm off the stem, as for a weed
    # partly under a crop leaf); the stem pixel is the plant's ground position.
    run = Run(cfg, world)
    for _ in range(9):
        run.frame()
    cam = run.tracker.cameras[1]
    mm_px = cam.mm_per_px()
    plant = world.plants[0]
    fds = []
    for k in (2, 3):
        fd = run.detections(k)
        dets = []
        for d in fd.detections:
            u, v = d.centroid_px
            if d.label == "weed":  # leaves 12 mm to the side (+u) of the stem
                d = replace(d, centroid_px=(u + 12.0 / mm_px, v), stem_px=(u, v))
            dets.append(d)
        fds.append(replace(fd, detections=tuple(dets)))
    ids = run.tracker.add_detections(fds[0])
    obj = run.tracker.objects[ids[0]]
    # the tracked point is the leaves' centroid; the ground position is the stem's
    assert np.hypot(obj.x_w_mm - plant.x_mm, obj.y_w_mm - plant.y_mm) == pytest.approx(
        12.0, abs=0.6
    )
    assert obj.stem_w_mm is not None
    assert np.hypot(obj.stem_w_mm[0] - plant.x_mm, obj.stem_w_mm[1] - plant.y_mm) < 0.5
    x8, y8 = run.tracker.vehicle_position(obj, run.t(8))
    assert x8 == pytest.approx(plant.x_mm - 80.0, abs=0.5)
    assert y8 == pytest.approx(plant.y_mm, abs=0.5)
    # a second view merges (at the stem) and averages its stem in
    assert run.tracker.add_detections(fds[1])[0] == obj.id and obj.n_stems == 2
    obj.status = "weed"
    [ws] = run.tracker.weed_states(run.t(8))
    assert (ws.x_mm, ws.y_mm) == pytest.approx((plant.x_mm - 80.0, plant.y_mm), abs=0.5)
    # without a stem the object stays at the detection's centroid
    run2 = Run(cfg, world)
    for _ in range(9):
        run2.frame()
    ids2 = run2.tracker.add_detections(replace(fds[0], detections=tuple(
        replace(d, stem_px=None) for d in fds[0].detections)))  # fmt: skip
    obj2 = run2.tracker.objects[ids2[0]]
    assert obj2.stem_w_mm is None
    assert obj2.ground_w_mm == pytest.approx((obj.x_w_mm, obj.y_w_mm), abs=0.01)


def test_a_hand_over_correction_moves_the_stem_with_the_tracked_point() -> None:
    from vision.bayes_filter import ClassBelief
    from vision.tracker.tracker import TrackedObject

    obj = TrackedObject(1, 10.0, 20.0, 100.0, 10.0, 10.0, ClassBelief(0.0), 1, 0)
    assert obj.ground_w_mm == (10.0, 20.0)
    obj.add_stem(12.0, 8.0)
    obj.add_stem(14.0, 10.0)
    assert obj.ground_w_mm == (13.0, 9.0) and obj.n_stems == 2
    obj.shift(-1.5, 2.0)
    assert (obj.x_w_mm, obj.y_w_mm) == (8.5, 22.0)
    assert obj.ground_w_mm == pytest.approx((11.5, 11.0))


def test_a_partial_view_matched_by_its_stem_does_not_move_the_tracked_point(cfg, world) -> None:
    # A weed mostly under a leaf: its visible part (40 mm^2 of 113) lies 15 mm beside its stem,
    # farther than the merge distance (8 mm) from the leaves' centroid of a full view.
    run = Run(cfg, world)
    for _ in range(9):
        run.frame()
    mm_px = run.tracker.cameras[1].mm_per_px()
    plant = world.plants[0]

    def view(k: int, partial: bool) -> FrameDetections:
        fd = run.detections(k)
        dets = []
        for d in fd.detections:
            if d.label == "weed":
                u, v = d.centroid_px
                d = replace(d, stem_px=(u, v))
                if partial:
                    d = replace(d, centroid_px=(u + 15.0 / mm_px, v), area_mm2=40.0)
            dets.append(d)
        return replace(fd, detections=tuple(dets))

    [oid, _] = run.tracker.add_detections(view(2, partial=True))
    obj = run.tracker.objects[oid]
    assert np.hypot(obj.x_w_mm - plant.x_mm, obj.y_w_mm - plant.y_mm) == pytest.approx(
        15.0, abs=0.6
    )
    # a full view (more area) matched by its stem: the tracked point restarts from it
    assert run.tracker.add_detections(view(3, partial=False))[0] == oid
    assert np.hypot(obj.x_w_mm - plant.x_mm, obj.y_w_mm - plant.y_mm) < 0.5
    assert obj.area_mm2 == pytest.approx(113.0)
    # a partial view again: its label and stem count, its centroid does not
    assert run.tracker.add_detections(view(4, partial=True))[0] == oid
    assert np.hypot(obj.x_w_mm - plant.x_mm, obj.y_w_mm - plant.y_mm) < 0.5
    assert obj.area_mm2 == pytest.approx(113.0)
    assert (obj.n_stems, obj.n_detections, obj.belief.n_weed_labels) == (3, 3, 3)
    assert obj.stem_w_mm is not None
    assert np.hypot(obj.stem_w_mm[0] - plant.x_mm, obj.stem_w_mm[1] - plant.y_mm) < 0.5


def test_a_long_weed_beside_a_crop_does_not_merge_into_it_by_its_stem(cfg, world) -> None:
    # A long grass blade (280 mm across, area like the beet's) whose stem is 40 mm from a
    # beet's: the leaves-based merge radius (a quarter of its extent, 70 mm) must not apply to
    # the stems, or its stem is averaged into the beet's and the crop zone moves 20 mm onto the
    # weed (Table 5, 1 m/s: a weed 11 mm from a beet stamped beside the beet's stem).
    run = Run(cfg, world)
    for _ in range(9):
        run.frame()
    mm_px = run.tracker.cameras[1].mm_per_px()
    crop = world.plants[1]
    fd = run.detections(2)
    [det_crop] = [replace(d, stem_px=d.centroid_px) for d in fd.detections if d.label == "crop"]
    u, v = det_crop.centroid_px
    uw = u + 40.0 / mm_px
    blade = replace(
        det_crop,
        centroid_px=(uw, v),
        stem_px=(uw, v),
        box_px=(int(uw - 140.0 / mm_px), int(v) - 3, int(280.0 / mm_px), 6),
        label="weed",
    )
    ids = run.tracker.add_detections(replace(fd, detections=(det_crop, blade)))
    assert None not in ids and ids[0] != ids[1]
    obj = run.tracker.objects[ids[0]]
    assert obj.stem_w_mm is not None
    assert np.hypot(obj.stem_w_mm[0] - crop.x_mm, obj.stem_w_mm[1] - crop.y_mm) < 0.5
    # the beet's next view still merges by its stem
    fd3 = run.detections(3)
    [det3] = [replace(d, stem_px=d.centroid_px) for d in fd3.detections if d.label == "crop"]
    assert run.tracker.add_detections(replace(fd3, detections=(det3,))) == [ids[0]]
    assert obj.n_stems == 2
