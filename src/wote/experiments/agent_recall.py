"""Which agents an imagined future drops (issue 13, item 3): each logged vehicle's (or
pedestrian's) pixel recall in a drawn future BEV, grouped by how it moves and where it was at t0.

The IoU of :mod:`wote.experiments.imagination` pools every pixel of a class, so it cannot say
which cars a world model leaves out. Here each agent of the class in the log at a future time is
one object: its target pixels are its box's pixels that the simulated future draws with its class
(the ego's box drawn over it takes the rest), and a drawn map recalls the share of them it labels
with the class too. Objects are grouped by

- **kind** (:func:`motion_kinds`, over the horizon from t0 to the future time, in the t0 ego
  frame): ``stationary`` (moves less than ``stationary_m``), ``lane_change_or_turn`` (more than
  ``lateral_m`` sideways in its own t0 frame, or a heading change over ``turn_rad``),
  ``same_direction``, ``crossing`` and ``oncoming`` (its t0 heading against the ego's: under
  45 degrees, 45 to 135, over 135);
- **origin** (:func:`origins`): where its centre was at t0, ``on_target`` (inside the target
  grid), ``ahead`` / ``behind`` (beyond the grid's x extent, whatever y), ``beside``, or
  ``unseen`` (not in the log at t0: no observation can know it).

Recall alone rewards painting the class everywhere, so :func:`scene_counts` also gives each
drawn map's pixels of the class where the target has none, and how many of those lie where the
class was at t0 (left behind: drawn where the agent was, not where it went).

Shape letters: A agents of the class, M drawn maps, K future times, H/W the target grid.
"""

from __future__ import annotations

import numpy as np

from wote.core.geometry import points_to_local, vectors_to_local, wrap_angle
from wote.core.raster import Grid, box_pixels
from wote.core.types import ObjectType, Scene
from wote.evaluation.compare import scene_bootstrap
from wote.features.bev import BevClass
from wote.sensors.common import ego_pose, object_boxes

CATEGORIES = {BevClass.VEHICLE: ObjectType.VEHICLE, BevClass.PEDESTRIAN: ObjectType.PEDESTRIAN}
KINDS = ("stationary", "same_direction", "lane_change_or_turn", "crossing", "oncoming")
ORIGINS = ("on_target", "ahead", "behind", "beside", "unseen")


def motion_kinds(
    xy0_m: np.ndarray,
    heading0_rad: np.ndarray,
    xy1_m: np.ndarray,
    heading1_rad: np.ndarray,
    stationary_m: float = 1.0,
    lateral_m: float = 1.5,
    turn_rad: float = np.deg2rad(20.0),
) -> np.ndarray:
    """Index into :data:`KINDS` ``(A,)`` of agents at ``xy0_m (A, 2)``, ``heading0_rad (A,)``
    now and ``xy1_m``, ``heading1_rad`` at the future time, all in the t0 ego frame (the ego
    heads along +x)."""
    step = np.asarray(xy1_m, float) - np.asarray(xy0_m, float)
    h0 = np.asarray(heading0_rad, float)
    lateral = np.abs(vectors_to_local(h0, step)[:, 1])  # sideways in its own t0 frame
    turn = np.abs(wrap_angle(np.asarray(heading1_rad, float) - h0))
    against = np.abs(wrap_angle(h0))
    kind = np.where(against > np.deg2rad(135.0), 4, np.where(against > np.deg2rad(45.0), 3, 1))
    kind = np.where((lateral > lateral_m) | (turn > turn_rad), 2, kind)
    return np.where(np.linalg.norm(step, axis=1) < stationary_m, 0, kind)


def origins(xy0_m: np.ndarray, valid0: np.ndarray, grid: Grid) -> np.ndarray:
    """Index into :data:`ORIGINS` ``(A,)`` of the agents' t0 centres ``(A, 2)`` (t0 ego
    frame; ``valid0 (A,)`` False where the agent is not in the log at t0)."""
    x, y = np.asarray(xy0_m, float).T
    out = np.where(x >= grid.x_max_m, 1, np.where(x < grid.x_min_m, 2, 0))
    out = np.where((out == 0) & ((y < grid.y_min_m) | (y >= grid.y_max_m)), 3, out)
    return np.where(np.asarray(valid0, bool), out, 4)


def scene_counts(
    scene: Scene,
    frames: np.ndarray,
    target: np.ndarray,
    drawn: np.ndarray,
    now: np.ndarray,
    grid: Grid,
    label: BevClass = BevClass.VEHICLE,
) -> dict[str, np.ndarray]:
    """Per-agent counts of one scene at the future ``frames (K,)`` (log frame indices) for the
    agents of ``label`` (a key of :data:`CATEGORIES`).

    An agent not in the log at t0 is grouped by its motion from its first frame after t0.

    Args:
        target: ``(K, H, W)`` simulated future labels (:class:`BevClass`), t0 ego frame.
        drawn: ``(M, K, H, W)`` labels of M drawn futures of the same proposal.
        now: ``(H, W)`` the t0 map's labels.
        grid: the target grid.

    Returns:
        ``kind``, ``origin`` ``(K, A)`` (-1 where the agent has no target pixel at that time),
        ``target_px (K, A)``, ``hit_px (M, K, A)``, ``false_px (M, K)`` (drawn pixels of the
        class where the target has none) and ``left_px (M, K)`` (those of them where the t0 map
        has the class).
    """
    ag, t0 = scene.agents, scene.t0_index
    origin_pose = ego_pose(scene, t0)
    category = int(CATEGORIES[BevClass(label)])
    agents = np.flatnonzero(ag.category == category)
    slot = np.full(len(ag.category), -1)
    slot[agents] = np.arange(len(agents))
    a, m, k = len(agents), len(drawn), len(frames)
    is_label = target == label  # (K, H, W)
    drawn_label = drawn == label  # (M, K, H, W)
    false = drawn_label & ~is_label
    out = {
        "kind": np.full((k, a), -1),
        "origin": np.full((k, a), -1),
        "target_px": np.zeros((k, a), np.int64),
        "hit_px": np.zeros((m, k, a), np.int64),
        "false_px": false.sum(axis=(2, 3)),
        "left_px": (false & (now == label)).sum(axis=(2, 3)),
    }
    for j, f in enumerate(frames):
        boxes = object_boxes(scene, int(f), origin_pose)
        sel = boxes.category == category
        owner, rows, cols = box_pixels(boxes.corners()[sel], grid)
        on = is_label[j, rows, cols]
        agent = slot[boxes.index[sel]][owner[on]]  # (P,) slot of each target pixel's agent
        out["target_px"][j] = np.bincount(agent, minlength=a)
        for d in range(m):
            hits = drawn_label[d, j, rows[on], cols[on]]
            out["hit_px"][d, j] = np.bincount(agent, weights=hits, minlength=a)
        present = np.flatnonzero(out["target_px"][j])
        track = agents[present]
        valid = ag.valid[t0 : int(f) + 1, track]  # (F, D)
        start = t0 + valid.argmax(axis=0)  # t0, or the first frame after it
        xy = points_to_local(origin_pose, ag.xy_m[[start, np.full_like(start, f)], track])
        heading = ag.heading_rad[[start, np.full_like(start, f)], track] - origin_pose[2]
        out["kind"][j, present] = motion_kinds(xy[0], heading[0], xy[1], heading[1])
        out["origin"][j, present] = origins(xy[0], valid[0], grid)
    return out


def group_counts(counts: list[dict[str, np.ndarray]], by: str, groups: int) -> np.ndarray:
    """``(N, K, G, 2 + M)`` per scene (N :func:`scene_counts` outputs) and group (``by``:
    ``"kind"`` or ``"origin"``, G = ``groups``): the agents with target pixels, their target
    pixels, then each drawn map's hits."""
    m, k = counts[0]["hit_px"].shape[:2] if counts else (0, 0)
    out = np.zeros((len(counts), k, groups, 2 + m))
    for n, c in enumerate(counts):
        for j in range(k):
            ok = c[by][j] >= 0
            g = c[by][j, ok]
            out[n, j, :, 0] = np.bincount(g, minlength=groups)
            out[n, j, :, 1] = np.bincount(g, weights=c["target_px"][j, ok], minlength=groups)
            for d in range(m):
                hits = c["hit_px"][d, j, ok]
                out[n, j, :, 2 + d] = np.bincount(g, weights=hits, minlength=groups)
    return out


def recall(grouped: np.ndarray) -> np.ndarray:
    """``(K, G, M)`` recall of each drawn map from ``group_counts`` output, pixels pooled over
    the scenes (NaN where a group has no pixel)."""
    sums = grouped.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return sums[..., 2:] / sums[..., 1:2]


def recall_difference(
    grouped: np.ndarray, a: int = 0, b: int = 1, samples: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Recall of drawn map ``a`` minus map ``b`` per (time, group), with a 95 % percentile
    bootstrap over scenes (a resample pools its scenes' pixels). Returns (difference, low,
    high), each ``(K, G)``."""

    def diff(part: np.ndarray) -> np.ndarray:
        r = recall(part)
        return r[..., a] - r[..., b]

    return scene_bootstrap(diff, grouped, samples, seed)
