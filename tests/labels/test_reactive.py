"""Reactive futures (issue 13, item 5): log replay reproduces the scorer exactly; with IDM agents
a follower brakes behind an ego that stops and the anchor's label and future BEV change."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _scene import make_scene

from wote.core.types import Agents, ObjectType, Trajectory
from wote.features.bev import BevClass, BevConfig
from wote.labels.future_flow import future_flow
from wote.labels.reactive import (
    FutureAgentsConfig,
    anchor_agents,
    dense_flows,
    future_bases,
    future_flows,
    score_with_agents,
)
from wote.metrics.context import ScoringContext
from wote.metrics.pdms import score_rollouts
from wote.scoring.score import EvalConfig, simulate_plans

BEV = BevConfig(pixel_size_m=1.0, height_px=32, width_px=64, x_min_m=-16.0)


def follower_scene():
    """make_scene with a car 12 m behind the ego at its speed, in its lane."""
    scene = make_scene(num_frames=70)
    n = scene.num_frames
    t = (np.arange(n) - scene.t0_index) * 0.1
    xy = np.zeros((n, 1, 2))
    xy[:, 0, 0] = -12.0 + 10.0 * t
    vel = np.tile([10.0, 0.0], (n, 1, 1))
    car = Agents(
        np.array(["follower"]),
        np.array([ObjectType.VEHICLE], np.int8),
        np.array([[4.7, 1.9, 1.6]]),
        xy,
        np.zeros((n, 1)),
        vel,
        np.ones((n, 1), bool),
    )
    return replace(scene, agents=car)


def plans() -> Trajectory:
    t = np.arange(1, 9) * 0.5
    stop = np.stack([np.minimum(10.0 * t - 2.5 * t**2, 10.0), 0 * t, 0 * t], -1)
    keep = np.stack([10.0 * t, 0 * t, 0 * t], -1)
    return Trajectory(np.stack([stop, keep]))


def test_log_replay_scores_as_the_scorer():
    scene = make_scene()
    states = simulate_plans(scene, plans())
    config = EvalConfig(ep_reference="proposal_set")
    agents = anchor_agents(scene, states, FutureAgentsConfig())
    ours = score_with_agents(scene, states, agents, config)
    scorer = replace(config.scorer, vehicle=scene.vehicle)
    theirs = score_rollouts(states, ScoringContext.from_scene(scene, scorer), scorer)
    for k in ("nc", "dac", "ep", "ttc", "comfort", "pdms"):
        np.testing.assert_allclose(ours[k], getattr(theirs, k), err_msg=k)


def test_idm_follower_reacts_to_each_anchor():
    scene = follower_scene()
    states = simulate_plans(scene, plans())
    log = anchor_agents(scene, states, FutureAgentsConfig())
    idm = anchor_agents(scene, states, FutureAgentsConfig(agents="idm"))
    assert np.array_equal(log[0].xy_m, log[1].xy_m)  # the log ignores the ego
    gap_stop = idm[0].xy_m[40, 0, 0] - states[0, 40, 0]
    gap_keep = idm[1].xy_m[40, 0, 0] - states[1, 40, 0]
    assert idm[0].xy_m[40, 0, 0] < idm[1].xy_m[40, 0, 0] - 5.0  # it brakes behind the stop
    assert gap_stop < 0 and gap_keep < 0  # and stays behind
    maps = future_bases(scene, idm, (2.0, 4.0), BEV)
    assert maps.shape == (2, 2, 32, 64)
    assert not np.array_equal(maps[0], maps[1])  # the follower is elsewhere in each future
    assert (maps == BevClass.VEHICLE).any()


def test_reactive_flow_moves_the_follower_as_each_anchor_makes_it_move():
    scene = follower_scene()
    states = simulate_plans(scene, plans())
    times = (2.0, 4.0)
    log = anchor_agents(scene, states, FutureAgentsConfig())
    index, values = future_flows(scene, log, times, BEV)
    assert values.shape == (2, 2, 2, len(index)) and len(index) > 0
    logged = future_flow(scene, times, BEV, "forward")
    for flow in dense_flows(index, values, BEV.grid.shape):  # log replay: the logged flow
        np.testing.assert_array_equal(flow, logged)
    idm = anchor_agents(scene, states, FutureAgentsConfig(agents="idm"))
    _, reactive = future_flows(scene, idm, times, BEV)
    d_row = reactive[:, :, 0].mean(-1)  # (anchors, times): the follower's forward motion, px
    assert d_row[0, 1] < d_row[1, 1] - 5.0  # it brakes behind the anchor that stops
    assert np.all(d_row > 0)  # and moves on in both (the log: 1 px = 1 m at 10 m/s)
    assert not np.array_equal(reactive[1], values[1])  # its own traffic, not the log's


def test_unknown_policy_is_an_error():
    with pytest.raises(ValueError, match="sim.agents"):
        FutureAgentsConfig(agents="replay")
