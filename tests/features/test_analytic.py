"""The analytic world model's inputs: constant-velocity objects from the past frames only, the
simulated ego box, the stamped maps."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from _scene import make_scene

from wote.core.observation import observe
from wote.features.analytic import (
    AnalyticConfig,
    analytic_flow,
    analytic_future_base,
    analytic_future_maps,
    forecast_boxes,
    simulated_ego_corners,
)
from wote.features.bev import BevClass, BevConfig, paint_objects, widened
from wote.features.inputs import InputSpec, encode_inputs
from wote.labels.future_flow import future_flow
from wote.sensors.common import ego_pose

BEV = BevConfig(pixel_size_m=0.5, height_px=128, width_px=128)  # x in [0, 64) m


def test_forecast_moves_agents_at_their_velocity_and_keeps_static_objects():
    scene = make_scene()  # lead car at x = 30 m, 6 m/s; a cone at x = 60 m
    two, four = forecast_boxes(observe(scene), (2.0, 4.0))
    lead = list(two.index).index(0)
    np.testing.assert_allclose(two.center_m[lead], [42.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(four.center_m[lead], [54.0, 0.0], atol=1e-9)
    cone = list(four.index).index(1)
    np.testing.assert_allclose(four.center_m[cone], [60.0, 1.2], atol=1e-9)


def test_forecast_never_reads_the_future():
    scene = make_scene()
    a = forecast_boxes(observe(scene), (2.0, 4.0))
    moved = replace(scene.agents, xy_m=scene.agents.xy_m.copy())
    moved.xy_m.setflags(write=True)
    moved.xy_m[scene.t0_index + 1 :] += 50.0  # rewrite every future position
    b = forecast_boxes(observe(replace(scene, agents=moved)), (2.0, 4.0))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.center_m, y.center_m)


def test_objects_unseen_for_long_are_dropped():
    scene = make_scene()
    valid = scene.agents.valid.copy()
    valid[scene.t0_index - 12 :, 0] = False  # the lead car last seen 1.3 s before t0
    agents = replace(scene.agents, valid=valid)
    boxes = forecast_boxes(observe(replace(scene, agents=agents)), (2.0,), AnalyticConfig(1.0))[0]
    assert 0 not in boxes.index


def test_maps_stamp_the_simulated_ego_over_the_forecast():
    scene = make_scene(speed_mps=8.0)
    obs = observe(scene)
    t = np.arange(1, 9) * 0.5
    plans = np.stack([np.stack([8.0 * t, 0 * t, 0 * t], -1), np.zeros((8, 3))])
    corners = simulated_ego_corners(obs, plans, (2.0, 4.0), BEV)
    assert corners.shape == (2, 2, 4, 2)
    ahead = corners[0, 0].mean(0)[0]
    assert 14.0 < ahead < 20.0  # 16 m at 8 m/s, box centre ahead of the rear axle
    assert corners[1, 1].mean(0)[0] < corners[0, 1].mean(0)[0]  # the stop plan stays behind
    base = analytic_future_base(obs, (2.0, 4.0), BEV)
    assert base.shape == (2, 128, 128) and not (base == BevClass.EGO).any()
    assert (base == BevClass.VEHICLE).any() and (base == BevClass.ROAD).any()
    maps = analytic_future_maps(base, corners, BEV)
    assert maps.shape == (2, 2, 128, 128)
    assert (maps[0, 0] == BevClass.EGO).sum() > 20


def test_flow_moves_each_object_pixel_by_its_constant_velocity():
    scene = make_scene()  # lead car at x = 30 m, 6 m/s; a cone at x = 60 m
    obs = observe(scene)
    flow = analytic_flow(obs, (2.0, 4.0), BEV)
    assert flow.shape == (2, 2, 128, 128) and flow.dtype == np.float32
    car = np.zeros((128, 128), np.uint8)
    paint_objects(car, forecast_boxes(obs, (0.0,))[0], BEV)  # the objects' pixels at t0
    lead = car == BevClass.VEHICLE
    assert lead.sum() > 20
    np.testing.assert_allclose(flow[0, 0][lead], 12.0 / 0.5)  # 12 m ahead in 2 s: 24 rows
    np.testing.assert_allclose(flow[1, 0][lead], 24.0 / 0.5)
    assert np.all(flow[:, 1][:, lead] == 0)  # straight on: no sideways motion
    assert np.all(flow[:, :, ~lead] == 0)  # the cone and the road stay where they are
    moved = replace(scene.agents, xy_m=scene.agents.xy_m.copy())
    moved.xy_m.setflags(write=True)
    moved.xy_m[scene.t0_index + 1 :] += 50.0  # the future is not read
    np.testing.assert_array_equal(
        analytic_flow(observe(replace(scene, agents=moved)), (2.0, 4.0), BEV), flow
    )


def test_splatting_the_current_car_along_its_flow_lands_it_where_the_log_has_it():
    """benchmarks/splat_ceiling.py: the lead car drives at constant velocity, so both the prior
    and the logged flow splat its t0 pixels onto its future box; a zero flow does not."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from splat_ceiling import splat_mask, vehicles

    scene = make_scene()
    origin = ego_pose(scene, scene.t0_index)
    now = vehicles(scene, scene.t0_index, origin, BEV)
    later = vehicles(scene, scene.t0_index + round(2.0 / scene.dt_s), origin, BEV)
    assert now.sum() > 20 and not (now & later).any()  # 12 m on: the boxes do not overlap

    def iou(flow: np.ndarray) -> float:
        moved = splat_mask(now, flow, 0.5)[0]
        return (moved & later).sum() / (moved | later).sum()

    assert iou(analytic_flow(observe(scene), (2.0,), BEV)) > 0.9
    assert iou(future_flow(scene, (2.0,), BEV, "forward")) > 0.9
    assert iou(np.zeros((1, 2, *BEV.grid.shape), np.float32)) == 0.0


def test_a_margin_widens_the_raster_and_the_prior_around_the_same_grid():
    """``InputSpec.margin_px``: the BEV raster and the flow prior cover the grid plus the margin,
    and inside the margin they are the margin-free inputs."""
    obs = observe(make_scene())
    margin = (6, 2, 3, 1)
    wide = widened(BEV, margin)
    assert (wide.height_px, wide.width_px) == (136, 132)
    assert (wide.x_min_m, wide.y_min_m) == (BEV.x_min_m - 3.0, BEV.y_min_m - 1.5)
    plain = InputSpec(bev=BEV, inputs=("bev_raster", "analytic_flow"), future_times_s=(2.0,))
    a = encode_inputs(obs, plain)
    b = encode_inputs(obs, replace(plain, margin_px=margin))
    assert b["bev_raster"].shape == (1, 136, 132) and b["analytic_flow"].shape == (1, 2, 136, 132)
    inside = np.s_[..., 6:134, 3:131]
    np.testing.assert_array_equal(b["bev_raster"][inside], a["bev_raster"])
    np.testing.assert_array_equal(b["analytic_flow"][inside], a["analytic_flow"])
