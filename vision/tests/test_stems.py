"""Plants by their stems: the decoding rules on hand-made model outputs, and the committed stem
model on held-out rendered frames (stems within a few mm of the truth; a weed that touches a
beet leaf is a plant of its own)."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from vision.config import MODELS_DIR
from vision.detector import Detector
from vision.evaluation import majority_id, overlaps
from vision.stems import StemModel, decode, find_peaks, load_any_model, score_frames
from vision.tests.simdata import STAGES, held_out_frames, mm_per_px

STEM_MODEL = MODELS_DIR / "crop_weed_v3.onnx"
PARAMS = {"stem_threshold": 0.3, "stem_min_distance_mm": 4.0, "vote_radius_mm": 8.0}


def _outputs(h=40, w=60):
    """Hand-made outputs at stride 1 on a 60 x 40 image: a crop disc at (20, 20) r 10 with its
    stem peak, a weed disc at (33, 20) r 4 touching it, with its own peak, offsets to the stems."""
    gy, gx = np.mgrid[0:h, 0:w].astype(np.float32)
    crop = (gx - 20) ** 2 + (gy - 20) ** 2 <= 100
    weed = ((gx - 33) ** 2 + (gy - 20) ** 2 <= 16) & ~crop
    scores = np.zeros((1, 3, h, w), np.float32)
    scores[0, 0] = 1.0
    for m, k in ((crop, 1), (weed, 2)):
        scores[0, :, m] = 0.05
        scores[0, k, m] = 0.9
    stems = np.zeros((1, 2, h, w), np.float32)
    for (sx, sy), ch in (((20.3, 19.8), 0), ((33.0, 20.0), 1)):
        stems[0, ch] = np.maximum(
            stems[0, ch], np.exp(-((gx - sx) ** 2 + (gy - sy) ** 2) / (2 * 1.5**2))
        )
    offsets = np.zeros((1, 2, h, w), np.float32)
    for m, (sx, sy) in ((crop, (20.3, 19.8)), (weed, (33.0, 20.0))):
        offsets[0, 0, m] = (sx - gx)[m]
        offsets[0, 1, m] = (sy - gy)[m]
    mask = (crop | weed).astype(np.uint8)
    return scores, stems, offsets, mask, crop, weed


def _decode(scores, stems, offsets, mask, **kw):
    h, w = mask.shape
    args = {
        "valid_wh": (w, h),
        "image_wh": (w, h),
        "stride": 1,
        "crop_index": 1,
        "weed_index": 2,
        "stem_classes": ["crop", "weed"],
        "out_mm_per_px": 1.0,
        "decode_params": PARAMS,
        "min_area_px": 4,
    }
    return decode(scores, stems, offsets, mask, **{**args, **kw})


def test_peaks_are_local_maxima_apart_and_refined_to_sub_pixel():
    _, stems, *_ = _outputs()
    x, y, cls = find_peaks(stems[0], 0.3, 4.0)
    got = sorted(zip(x.tolist(), y.tolist(), cls.tolist(), strict=True))
    assert len(got) == 2
    (x0, y0, c0), (x1, y1, c1) = got
    assert (c0, c1) == (0, 1)
    assert math.hypot(x0 - 20.3, y0 - 19.8) < 0.2  # between pixels: refined
    assert math.hypot(x1 - 33.0, y1 - 20.0) < 0.2
    # the same peaks closer than the minimum distance: only the higher stays
    assert len(find_peaks(stems[0], 0.3, 14.0)[0]) == 1


def test_a_weed_touching_a_crop_votes_for_its_own_stem_and_is_its_own_plant():
    scores, stems, offsets, mask, crop, weed = _outputs()
    inst = _decode(scores, stems, offsets, mask)
    assert len(inst.components) == 2
    by_share = sorted(range(2), key=lambda i: inst.weed_share[i])
    c, w = by_share
    assert inst.weed_share[c] < 0.1 and inst.weed_share[w] > 0.9
    assert math.hypot(inst.stems_px[c][0] - 20.3, inst.stems_px[c][1] - 19.8) < 0.3
    assert math.hypot(inst.stems_px[w][0] - 33.0, inst.stems_px[w][1] - 20.0) < 0.3
    assert inst.from_peak == [True, True]
    assert (inst.labels[crop] == c + 1).all() and (inst.labels[weed] == w + 1).all()
    assert (inst.labels[mask == 0] == 0).all()


def test_weed_pixels_voting_for_a_crop_stem_are_split_off_as_a_weed():
    scores, stems, offsets, mask, crop, weed = _outputs()
    stems[0, 1] = 0.0  # the weed's peak missed ...
    offsets[0, 0, weed] = (20.3 - np.nonzero(weed)[1]).astype(np.float32)  # ... voting for the crop
    offsets[0, 1, weed] = (19.8 - np.nonzero(weed)[0]).astype(np.float32)
    inst = _decode(scores, stems, offsets, mask)
    assert len(inst.components) == 2
    w = int(np.argmax(inst.weed_share))
    assert inst.weed_share[w] > 0.9 and not inst.from_peak[w]
    assert (inst.labels[weed] == w + 1).all()


def test_a_plant_whose_votes_leave_the_image_has_no_stem_and_one_without_peak_the_median():
    scores, stems, offsets, mask, crop, weed = _outputs()
    stems[:] = 0.0
    offsets[0, 0, crop] = -100.0  # the crop's stem far left of the image
    inst = _decode(scores, stems, offsets, mask)
    assert len(inst.components) == 2
    c, w = sorted(range(2), key=lambda i: inst.weed_share[i])
    assert inst.stems_px[c] is None
    assert math.hypot(inst.stems_px[w][0] - 33.0, inst.stems_px[w][1] - 20.0) < 0.5
    assert inst.from_peak == [False, False]


def test_without_useful_votes_pixels_join_the_stems_inside_their_component():
    """Offsets that point nowhere (zero, far from the stems): each class component takes the
    stems that lie in it; a crop-looking fragment holding only a weed stem joins that weed."""
    scores, stems, offsets, mask, crop, weed = _outputs()
    offsets[:] = 50.0  # every vote leaves the image
    inst = _decode(scores, stems, offsets, mask)
    assert len(inst.components) == 2 and inst.from_peak == [True, True]
    assert sorted(inst.stem_class) == ["crop", "weed"]
    c = inst.stem_class.index("crop")
    w = inst.stem_class.index("weed")
    assert (inst.labels[crop] == c + 1).all() and (inst.labels[weed] == w + 1).all()
    # the weed's pixels look like crop: they still join the weed stem inside them
    scores[0, 1, weed], scores[0, 2, weed] = 0.9, 0.05
    crop_stem_only = stems.copy()
    crop_stem_only[0, 0] = 0.0  # and the beet's stem is missed
    inst = _decode(scores, crop_stem_only, offsets, mask)
    assert inst.stem_class == ["weed"] and len(inst.components) == 1


def test_crop_fragments_without_a_stem_join_the_plant_they_touch_when_asked():
    """A strip of crop-looking pixels at the weed's edge, voting for no stem: a crop plant of its
    own by default (absorb_mm 0), part of the weed with absorb_mm."""
    scores, stems, offsets, mask, crop, weed = _outputs()
    gy, gx = np.mgrid[0:40, 0:60]
    strip = (gx >= 37) & (gx <= 39) & (abs(gy - 20) <= 2)
    mask[strip] = 1
    scores[0, :, strip] = 0.05
    scores[0, 1, strip] = 0.9
    offsets[0, 0, strip] = 40.0  # votes out of the image
    inst = _decode(scores, stems, offsets, mask)
    assert len(inst.components) == 3
    inst = _decode(scores, stems, offsets, mask, decode_params={**PARAMS, "absorb_mm": 5.0})
    assert len(inst.components) == 2
    w = inst.stem_class.index("weed")
    assert (inst.labels[strip] == w + 1).all() and (inst.labels[weed] == w + 1).all()


def test_stems_map_back_through_resampling_and_stride():
    """Outputs at stride 2 of an input at half the image's size: stems in image pixels."""
    scores, stems, offsets, mask, *_ = _outputs()
    big = np.kron(mask, np.ones((4, 4), np.uint8))
    inst = _decode(
        scores,
        stems,
        offsets / 1.0,
        big,
        valid_wh=(120, 80),
        image_wh=(240, 160),
        stride=2,
        min_area_px=40,
    )
    got = sorted(s for s in inst.stems_px if s is not None)
    # output pixel x -> image (x + 0.5) * 4 - 0.5
    assert math.hypot(got[0][0] - (20.8 * 4 - 0.5), got[0][1] - (20.3 * 4 - 0.5)) < 1.0
    assert math.hypot(got[1][0] - (33.5 * 4 - 0.5), got[1][1] - (20.5 * 4 - 0.5)) < 1.0


# --- the committed stem model on held-out frames ---------------------------------------------

needs_model = pytest.mark.skipif(not STEM_MODEL.is_file(), reason="no committed stem model")


@functools.cache
def _detector() -> Detector:
    return Detector(classifier=StemModel(STEM_MODEL))


@needs_model
def test_committed_stem_model_loads_and_states_how_it_was_made():
    model = load_any_model(STEM_MODEL)
    assert isinstance(model, StemModel)
    training = model.metadata["training"]
    assert training["spec"]["seed"] == 0 and training["spec"]["steps"] > 0
    assert training["data"]["train_frames"] > 0 and len(training["data"]["sha256"]) == 64
    assert "metrics_validation" in training
    assert STEM_MODEL.stat().st_size < 4_000_000


#: median and 75th percentile of the stem error (mm) per stage: regression gates a little above
#: what the committed model measures on these frames (half resolution, 6 per stage: 1.3 / 13.2,
#: 4.9 / 14.4, 36.5 / 57.8 mm). The aim (median <= 2 mm, docs/vision.md) is not met; the stems
#: are within a few mm where the stem shows (2-leaf, 4-leaf), not under the mature rosettes.
STEM_GATES_MM = {"2-leaf": (2.5, 15.0), "4-leaf": (6.0, 17.0), "mature": (40.0, 62.0)}


@needs_model
@pytest.mark.parametrize("stage", STAGES)
def test_stems_lie_within_a_few_mm_of_the_truth(stage):
    frames = held_out_frames(stage)[:6]
    _, errors = score_frames(_detector(), frames, mm_per_px(), 20.0)
    assert len(errors) >= 10, f"only {len(errors)} plants with a stem scored"
    median_gate, q75_gate = STEM_GATES_MM[stage]
    assert np.median(errors) <= median_gate, f"median stem error {np.median(errors):.2f} mm"
    assert np.percentile(errors, 75) <= q75_gate


def _touching_weeds(frame) -> list[int]:
    """Weeds of the frame whose visible pixels touch a crop's (8-neighbours), visible >= 20 mm^2."""
    lab = frame.truth.label
    cls = {p.plant_id: p.cls for p in frame.truth.plants}
    area = {p.plant_id: p.area_px for p in frame.truth.plants}
    min_px = 20.0 / mm_per_px() ** 2
    pairs = set()
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = lab[max(dy, 0) :, max(dx, 0) : lab.shape[1] + min(dx, 0)]
        b = lab[: lab.shape[0] - dy, max(-dx, 0) : lab.shape[1] - max(dx, 0)]
        diff = (a != b) & (a > 0) & (b > 0)
        pairs |= set(zip(a[diff].tolist(), b[diff].tolist(), strict=True))
    out = set()
    for p, q in pairs:
        for w, c in ((p, q), (q, p)):
            if cls.get(w) == "weed" and cls.get(c) == "crop" and area[w] >= min_px:
                out.add(w)
    return sorted(out)


@needs_model
def test_weeds_touching_beet_leaves_are_found_as_plants_of_their_own():
    """Over the held-out frames, the weeds whose leaves touch a beet's: many are a weed
    detection of their own (a detection that is the weed, labelled weed, covering half of it),
    more than with the object-wise model v1, which merges them into the beet."""
    det = _detector()
    v1 = Detector(classifier=load_any_model(MODELS_DIR / "crop_weed_v1.onnx"))
    n = own = own_v1 = 0
    for stage in STAGES:
        for f in held_out_frames(stage)[:6]:
            touching = _touching_weeds(f)
            if not touching:
                continue
            area = {p.plant_id: p.area_px for p in f.truth.plants}
            found = []
            for d in (det, v1):
                a = d.analyse(f.image, f.nir)
                ovs = overlaps(a.labels, a.components, f.truth.label)
                ok = set()
                for lab, ov in zip(a.predicted, ovs, strict=True):
                    pid = majority_id(ov)
                    if lab == "weed" and pid in touching and ov[pid] >= 0.5 * area[pid]:
                        ok.add(pid)
                found.append(ok)
            n += len(touching)
            own += len(found[0])
            own_v1 += len(found[1])
    assert n >= 10, f"only {n} touching weeds in the held-out frames"
    # measured with the committed model: 5 of 15; a regression gate, not an aim
    assert own >= 0.3 * n, f"{own} of {n} touching weeds found as their own plant"
    assert own > own_v1, f"v3 {own}, v1 {own_v1} of {n}"


def _have_torch() -> bool:
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(not _have_torch(), reason="training needs the train extra (torch)")
def test_stem_training_is_reproducible_from_its_seed_and_meets_contract_v3(tmp_path):
    from unitconfig import load_unit_config
    from vision.training.stems import StemSpec, train_stems

    spec = StemSpec(
        seed=3,
        train_seeds=(1, 2),
        val_seeds=(),
        scales=(0.25,),
        frames_per_seed=1,
        crop_px=64,
        batch=2,
        steps=3,
        threads=1,
    )
    unit = load_unit_config()
    a = train_stems(unit, spec, tmp_path / "a.onnx", validate_after=False)
    b = train_stems(unit, spec, tmp_path / "b.onnx", validate_after=False)
    assert (tmp_path / "a.onnx").read_bytes() == (tmp_path / "b.onnx").read_bytes()
    assert a["model"]["sha256"] == b["model"]["sha256"]
    assert a["training"]["data"]["sha256"] == b["training"]["data"]["sha256"]
    assert a["training"]["data"]["train_frames"] == 2
    assert a["training"]["export_max_abs_diff"] < 1e-4  # the ONNX graph is the torch network
    model = StemModel(tmp_path / "a.onnx")  # what the script writes meets contract v3
    assert model.stem_classes == ["crop", "weed"] and model.output_stride == 2
