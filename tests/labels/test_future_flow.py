"""The backward-flow target of the fine BEV path: a car's pixels point to where the same point of
the car was at t0, the empty scene stays, a newcomer and the place a car left are unknown."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _scene import make_scene

from wote.core.types import Agents, ObjectType, ValidationError
from wote.features.bev import BevClass, BevConfig, future_bev_maps
from wote.labels.future_flow import future_flow

BEV = BevConfig(pixel_size_m=1.0, height_px=64, width_px=64, x_min_m=0.0)


def test_lead_car_flows_back_along_its_motion():
    scene = make_scene()  # the lead car drives at 6 m/s from 30 m ahead
    agents = replace(scene.agents, size_m=np.array([[4.7, 1.9, 1.6], [2.0, 2.0, 0.7]]))
    scene = replace(scene, agents=agents)  # a cone large enough to cover pixels
    flow = future_flow(scene, (2.0, 4.0), BEV)
    assert flow.shape == (2, 2, 64, 64) and flow.dtype == np.float32
    states = np.zeros((1, 41, 3))  # an ego that stays at the origin (its box is not in the flow)
    maps = future_bev_maps(scene, states, (2.0, 4.0), BEV)[0]
    now = future_bev_maps(scene, states, (0.0,), BEV)[0, 0]
    for k, shift_m in enumerate((12.0, 24.0)):
        car = maps[k] == BevClass.VEHICLE
        assert car.sum() > 4
        np.testing.assert_allclose(flow[k, 0][car], -shift_m, atol=1e-4)
        np.testing.assert_allclose(flow[k, 1][car], 0.0, atol=1e-4)
        left = ~car & (now == BevClass.VEHICLE)  # where the car was and no longer is
        assert left.sum() > 4 and np.all(np.isnan(flow[k][:, left]))
        still = ~car & ~left & (maps[k] != BevClass.STATIC_OBJECT)
        assert np.all(flow[k][:, still] == 0)
    # the cone stays: its pixels are known and zero
    cone = maps[0] == BevClass.STATIC_OBJECT
    assert cone.any() and np.all(flow[0][:, cone] == 0)


def turning_scene():
    """A car 20 m ahead that turns left at 0.3 rad/s while driving 8 m/s; a car that appears."""
    scene = make_scene()
    n, t0 = scene.num_frames, scene.t0_index
    t = (np.arange(n) - t0) * 0.1
    heading = 0.3 * t
    xy = np.zeros((n, 2, 2))
    xy[:, 0, 0] = 20.0 + np.sin(heading) * 8.0 / 0.3
    xy[:, 0, 1] = (1 - np.cos(heading)) * 8.0 / 0.3
    xy[:, 1] = [20.0, -10.0]
    valid = np.ones((n, 2), bool)
    valid[: t0 + 1, 1] = False  # the second car is not in the log at t0
    agents = Agents(
        np.array(["turner", "newcomer"]),
        np.array([ObjectType.VEHICLE, ObjectType.VEHICLE], np.int8),
        np.array([[4.7, 1.9, 1.6], [4.7, 1.9, 1.6]]),
        xy,
        np.stack([heading, np.zeros(n)], -1),
        np.zeros((n, 2, 2)),
        valid,
    )
    return replace(scene, agents=agents)


def test_turning_car_points_into_its_current_box_and_a_newcomer_is_unknown():
    scene = turning_scene()
    flow = future_flow(scene, (2.0,), BEV)[0]  # (2, H, W)
    maps = future_bev_maps(scene, np.zeros((1, 41, 3)), (2.0,), BEV)[0, 0]
    car = maps == BevClass.VEHICLE
    known = car & np.isfinite(flow[0])
    rows, cols = np.nonzero(known)
    centres = BEV.grid.pixel_centres()[rows, cols]  # (P, 2) metres
    source = centres + flow[:, rows, cols].T * BEV.pixel_size_m
    t0 = scene.t0_index
    offset = source - scene.agents.xy_m[t0, 0]  # the turner's box at t0 (heading 0)
    assert np.all(np.abs(offset[:, 0]) <= 4.7 / 2 + 1e-6)
    assert np.all(np.abs(offset[:, 1]) <= 1.9 / 2 + 1e-6)
    assert np.abs(flow[1][known]).max() > 1.0  # it moved sideways too
    newcomer = car & ~np.isfinite(flow[0])
    assert newcomer.sum() >= 4 and np.all(np.isnan(flow[:, newcomer]))
    # no object at all at t0: every object pixel later is unknown, the rest stays
    valid = scene.agents.valid.copy()
    valid[: scene.t0_index + 1] = False
    alone = future_flow(replace(scene, agents=replace(scene.agents, valid=valid)), (2.0,), BEV)[0]
    assert np.all(np.isnan(alone[:, car])) and np.all(alone[:, ~car] == 0)


def test_times_past_the_log_name_the_scene():
    with pytest.raises(ValidationError, match="hand_built"):
        future_flow(make_scene(num_frames=40), (4.0,), BEV)


def test_forward_flow_moves_the_current_car_to_where_it_goes():
    scene = make_scene()
    flow = future_flow(scene, (2.0, 4.0), BEV, motion="forward")
    now = future_bev_maps(scene, np.zeros((1, 41, 3)), (0.0,), BEV)[0, 0]
    car = now == BevClass.VEHICLE
    for k, shift_m in enumerate((12.0, 24.0)):
        np.testing.assert_allclose(flow[k, 0][car], shift_m, atol=1e-4)
        assert np.all(flow[k][:, ~car] == 0)
    turning = turning_scene()  # the turner's t0 pixels land inside its box at 2 s
    flow = future_flow(turning, (2.0,), BEV, motion="forward")[0]
    now = future_bev_maps(turning, np.zeros((1, 41, 3)), (0.0,), BEV)[0, 0]
    rows, cols = np.nonzero(now == BevClass.VEHICLE)
    end = BEV.grid.pixel_centres()[rows, cols] + flow[:, rows, cols].T * BEV.pixel_size_m
    f = turning.t0_index + 20
    heading = turning.agents.heading_rad[f, 0]
    rel = end - turning.agents.xy_m[f, 0]
    lon = rel[:, 0] * np.cos(heading) + rel[:, 1] * np.sin(heading)
    lat = -rel[:, 0] * np.sin(heading) + rel[:, 1] * np.cos(heading)
    assert np.all(np.abs(lon) <= 4.7 / 2 + 1e-6) and np.all(np.abs(lat) <= 1.9 / 2 + 1e-6)
    with pytest.raises(ValueError, match="motion"):
        future_flow(scene, (2.0,), BEV, motion="sideways")
