"""The model's inputs from an observation (no ground truth): encoded as the training cache stores
them and as inference builds them, so the model sees the same bytes in both.

:func:`encode_inputs` gives numpy arrays (``status (8,)`` float32; ``camera (3, H, W)`` uint8 =
x * 255 and ``lidar (C, G, G)`` uint8 = x * hist_max_per_pixel, each float32 where that would not
be lossless; ``bev_raster (F, H, W)`` uint8 BEV labels of the last F frames; ``analytic_future
(K, H, W)`` uint8, the analytic world model's map and constant-velocity objects at the K future
times, :mod:`wote.features.analytic`; ``analytic_flow (K, 2, H, W)`` float16, the same forecast
as a forward flow in pixels, the fine path's motion prior); :func:`decode_inputs` turns them into
the model's unbatched tensors (``ego_status``, ``camera``, ``lidar``, ``bev_raster (L * F, H,
W)`` one-hot, ``analytic_future`` kept as uint8 labels, ``analytic_flow`` float32). With
``margin_px`` the BEV raster and the analytic flow cover the BEV grid widened by that many pixels
on each side (:func:`wote.features.bev.widened`; the fine path's wider map).

The sensor randomness of an observation is a function of (seed, token) only
(:func:`sensor_rng`), so a scene's features do not depend on the order scenes are processed in.

Shape letters: F raster frames, L BEV classes, C channels, G LiDAR grid, H/W image or raster.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from wote.core.observation import Observation
from wote.features.analytic import analytic_flow, analytic_future_base
from wote.features.bev import NUM_BEV_CLASSES, BevConfig, bev_semantic_map, widened
from wote.features.transfuser import (
    TransfuserFeatureConfig,
    build_features,
    ego_status_feature,
)
from wote.sensors.common import ego_pose

INPUTS = ("camera", "lidar", "bev_raster", "analytic_future", "analytic_flow")
ANALYTIC_INPUTS = frozenset({"analytic_future", "analytic_flow"})  # read the future times
CAMERA_SCALE = 255.0


@dataclass(frozen=True)
class InputSpec:
    """Which inputs a model reads besides the ego status (a subset of ``INPUTS``) and how they are
    made: sensor features, the BEV raster's grid, frames and spacing, the sensor seed."""

    features: TransfuserFeatureConfig = field(default_factory=TransfuserFeatureConfig)
    bev: BevConfig = field(default_factory=BevConfig)
    inputs: tuple[str, ...] = ()
    bev_raster_frames: int = 1
    bev_raster_interval_frames: int = 5
    sensor_seed: int = 0
    future_times_s: tuple[float, ...] = ()  # of ``analytic_future`` and ``analytic_flow``
    # pixels more on the x_min, x_max, y_min, y_max sides of ``bev_raster`` and ``analytic_flow``
    margin_px: tuple[int, int, int, int] = (0, 0, 0, 0)

    def __post_init__(self) -> None:
        unknown = set(self.inputs) - set(INPUTS)
        if unknown:
            raise ValueError(f"inputs: unknown {sorted(unknown)}; known {INPUTS}")


def sensor_rng(token: str, seed: int) -> np.random.Generator:
    """The sensor randomness of a scene: a function of (seed, token) only."""
    digest = int.from_bytes(hashlib.sha256(token.encode()).digest()[:8], "little")
    return np.random.default_rng([seed, digest])


def _quantise(x: np.ndarray, scale: float) -> np.ndarray:
    """uint8 ``round(x * scale)`` when that decodes back to exactly ``x``, else ``x`` float32."""
    q = np.round(x.astype(np.float64) * scale)
    if q.min(initial=0) >= 0 and q.max(initial=0) <= 255:
        q = q.astype(np.uint8)
        if np.array_equal(_dequantise(q, scale), x):
            return q
    return x.astype(np.float32)


def _dequantise(q: np.ndarray, scale: float) -> np.ndarray:
    return (q.astype(np.float64) / scale).astype(np.float32) if q.dtype == np.uint8 else q


def bev_raster_labels(observation: Observation, spec: InputSpec) -> np.ndarray:
    """``(F, H, W)`` uint8 BEV labels of the last F observed frames in the t0 ego frame, oldest
    first (frames before the log start repeat frame 0)."""
    past = observation.history
    t0 = past.t0_index
    origin = ego_pose(past, t0)
    frames = [
        max(t0 - k * spec.bev_raster_interval_frames, 0) for k in range(spec.bev_raster_frames)
    ]
    bev = widened(spec.bev, spec.margin_px)
    return np.stack([bev_semantic_map(past, f, origin, bev) for f in reversed(frames)])


def encode_inputs(observation: Observation, spec: InputSpec) -> dict[str, np.ndarray]:
    """Encoded model inputs of an observation (see the module docstring)."""
    out = {"status": ego_status_feature(observation)}
    if "camera" in spec.inputs or "lidar" in spec.inputs:
        rng = sensor_rng(observation.token, spec.sensor_seed)
        f = build_features(observation, rng, spec.features)
        if "camera" in spec.inputs:
            out["camera"] = _quantise(f.camera, CAMERA_SCALE)
        if "lidar" in spec.inputs:
            out["lidar"] = _quantise(f.lidar, spec.features.hist_max_per_pixel)
    if "bev_raster" in spec.inputs:
        out["bev_raster"] = bev_raster_labels(observation, spec)
    if "analytic_future" in spec.inputs:
        out["analytic_future"] = analytic_future_base(observation, spec.future_times_s, spec.bev)
    if "analytic_flow" in spec.inputs:
        flow = analytic_flow(observation, spec.future_times_s, widened(spec.bev, spec.margin_px))
        out["analytic_flow"] = flow.astype(np.float16)  # 0.03 px steps at 60 px: plenty
    return out


def decode_inputs(raw: dict[str, np.ndarray], spec: InputSpec) -> dict[str, Tensor]:
    """Encoded inputs -> the model's features (unbatched tensors)."""
    out = {"ego_status": torch.from_numpy(np.asarray(raw["status"], np.float32))}
    if "camera" in raw:
        out["camera"] = torch.from_numpy(_dequantise(raw["camera"], CAMERA_SCALE))
    if "lidar" in raw:
        out["lidar"] = torch.from_numpy(_dequantise(raw["lidar"], spec.features.hist_max_per_pixel))
    if "bev_raster" in raw:
        labels = raw["bev_raster"]  # (F, H, W)
        classes = np.arange(NUM_BEV_CLASSES, dtype=labels.dtype)[None, :, None, None]
        onehot = (labels[:, None] == classes).astype(np.float32)  # (F, L, H, W)
        out["bev_raster"] = torch.from_numpy(onehot.reshape(-1, *labels.shape[1:]))
    if "analytic_future" in raw:
        out["analytic_future"] = torch.from_numpy(np.ascontiguousarray(raw["analytic_future"]))
    if "analytic_flow" in raw:
        out["analytic_flow"] = torch.from_numpy(np.asarray(raw["analytic_flow"], np.float32))
    return out
