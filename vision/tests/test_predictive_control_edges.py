"""The size rule's exact edge (paper section 3): a weed of exactly ``spray_min_area_mm2`` is
sprayed ("at least"), one just below it is stamped."""

from __future__ import annotations

import math

from gateway.messages import TargetList
from unitconfig import load_unit_config
from vision.predictive_control import PredictiveController, Velocity, WeedState


def test_a_weed_exactly_at_spray_min_area_is_sprayed() -> None:
    cfg = load_unit_config()
    edge = cfg.tool_choice.spray_min_area_mm2
    pc = PredictiveController(cfg)
    at = WeedState(object_id=1, t_ns=0, x_mm=-400.0, y_mm=0.0, area_mm2=edge, length_mm=20.0)
    [m] = pc.plan(at, Velocity(0.2), now_ns=0)
    assert m.list == TargetList.SPRAY
    below = math.nextafter(edge, 0.0)
    w = WeedState(object_id=2, t_ns=0, x_mm=-300.0, y_mm=0.0, area_mm2=below, length_mm=20.0)
    [n] = pc.plan(w, Velocity(0.2), now_ns=0)
    assert n.list in (TargetList.FRONT_STAMP, TargetList.REAR_STAMP)
