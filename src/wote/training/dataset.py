"""Training data for the learned agents: a torch Dataset over a scene dataset, served from the
on-disk cache of :mod:`wote.training.cache` (build it with :func:`prepare_cache`).

An item is ``(features, targets)``, dicts of unbatched tensors (N anchors, S sampled anchors, K_t
future times, F raster frames, L = 8 BEV classes):

* features (no ground truth; :func:`wote.features.inputs.encode_inputs` of the observation):
  ``ego_status (8,)`` float32 and the encoder's inputs: ``camera (3, H, W)`` and ``lidar (C, G,
  G)`` float32 (multi-sweep LiDAR: ``features.lidar_seq_len`` sweeps stacked as channels), and
  ``bev_raster (L * F, H, W)`` float32 for the privileged raster encoder: one-hot BEV semantics
  of the last F frames (oldest first, every ``bev_raster_interval_frames``; frames before the log
  start repeat frame 0), all drawn in the t0 ego frame with the current ego box.
* targets: ``trajectory (8, 3)`` float32 (the expert), ``bev_semantic (H, W)`` uint8; with
  anchors ``sim_rewards (N, 5)`` float32 (NC, DAC, EP, TTC, comfort: the precomputed anchor
  scores of :mod:`wote.labels.anchor_scores`, or, without them, scored in the cache build by the
  same evaluation path); with future times ``sampled_index (S,)`` int64 and ``future_bev_semantic
  (S, K_t, H, W)`` uint8: the BEV at each time with the ego box where the **simulator** took the ego
  tracking that anchor (LQR + bicycle, log-replay agents), not the raw anchor pose on the log;
  with ``spec.future_flow`` also ``future_flow (K_t, 2, H, W)`` float32, how each pixel's content
  moves (pixels; NaN unknown; :mod:`wote.labels.future_flow`), or ``(S, K_t, 2, H, W)``, each
  sampled anchor's own, with reactive agents (forward motion, :mod:`wote.labels.reactive`).
  Label maps stay uint8 here (less to move between processes); the trainer makes them long.
  With ``ego_corners`` the features also hold ``anchor_ego_corners (N, K, 4, 2)`` float32: each
  anchor's ego box where the simulator takes it from the current state (what the car can compute
  at t0; the models with simulated ego boxes read it).

Anchor sampling: the S anchors of item i in epoch e are ``rng.choice(N, S, replace=False)`` with
``rng = np.random.default_rng([sampling_seed, e, i])``: the same for any worker count, DDP rank
or resumed run. The epoch reaches the DataLoader workers inside the index: :class:`EpochSampler`
yields ``e * len + i`` (``dataset[i]`` with ``i < len`` is epoch 0).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset, Sampler

from wote.core.parallel import BACKENDS
from wote.features.inputs import INPUTS, decode_inputs
from wote.features.transfuser import TransfuserFeatureConfig
from wote.labels.anchors import Anchors
from wote.labels.future_bev import stamp_future_bev
from wote.labels.reactive import FutureAgentsConfig, dense_flows
from wote.labels.targets import TargetConfig
from wote.scoring.score import EvalConfig
from wote.training.cache import CacheSpec, build_cache, read_manifest


@dataclass(frozen=True)
class DataConfig:
    """Where the data is and how items are built. ``anchors``: a ``wote.labels.anchors`` npz or an
    ``(N, 8, 3)`` .npy ("" = the one saved in ``anchor_scores``); ``anchor_scores``: a folder
    from :func:`wote.labels.anchor_scores.score_anchors` ("" = score in the cache build, same
    scorer); ``cache_dir`` "" = ``<out_dir>/cache``; ``future_times_s`` () = the world model's steps
    (``targets.future_times_s`` is not used). ``scoring.sim`` simulates the anchor rollouts;
    ``scoring`` also scores them when no ``anchor_scores`` are given. ``sim.agents``: how the
    other agents move in the anchors' futures, ``log_replay`` or reactive ``idm``
    (:mod:`wote.labels.reactive`; labels then come from the cache build)."""

    dataset: str = ""
    val_dataset: str = ""
    anchors: str = ""
    anchor_scores: str = ""
    cache_dir: str = ""
    features: TransfuserFeatureConfig = field(default_factory=TransfuserFeatureConfig)
    targets: TargetConfig = field(default_factory=TargetConfig)
    scoring: EvalConfig = field(default_factory=lambda: EvalConfig(ep_reference="proposal_set"))
    future_times_s: tuple[float, ...] = ()
    num_sampled: int = 1  # S anchors per item whose future BEV is supervised
    bev_raster_frames: int = 1
    bev_raster_interval_frames: int = 5
    sensor_seed: int = 0
    sampling_seed: int = 0
    sim: FutureAgentsConfig = field(default_factory=FutureAgentsConfig)  # sim.agents: log | idm
    store_rollouts: bool = True
    cache_workers: int = 1
    cache_backend: str = "process"  # process | ray | serial (wote.core.parallel)

    def __post_init__(self) -> None:
        if (
            self.num_sampled < 1
            or self.bev_raster_frames < 1
            or self.bev_raster_interval_frames < 1
        ):
            raise ValueError(
                "DataConfig: num_sampled, bev_raster_frames and "
                "bev_raster_interval_frames must be >= 1"
            )
        if self.cache_backend not in BACKENDS:
            raise ValueError(f"DataConfig.cache_backend: {self.cache_backend!r} not in {BACKENDS}")


def make_spec(
    data: DataConfig,
    inputs: tuple[str, ...],
    future_times_s: tuple[float, ...],
    anchors=None,
    future_flow: str = "",
    margin_px: tuple[int, int, int, int] = (0, 0, 0, 0),
) -> CacheSpec:
    """The cache spec of a run: ``inputs`` the model reads (subset of ``INPUTS``), the future
    BEV times, the :class:`~wote.labels.anchors.Anchors` (None: no anchor targets at all), the
    motion of the futures' flow targets to cache ("": none; :mod:`wote.labels.future_flow`) and
    the pixels by which the BEV raster and the analytic flow are wider than the BEV grid."""
    unknown = set(inputs) - set(INPUTS)
    if unknown:
        raise ValueError(f"inputs: unknown {sorted(unknown)}; known {INPUTS}")
    labels = ""
    if anchors is not None:
        labels = (
            f"precomputed:{Path(data.anchor_scores).resolve()}"
            if data.anchor_scores
            else "computed"
        )
    return CacheSpec(
        data.features,
        data.targets,
        data.scoring,
        tuple(inputs),
        tuple(future_times_s) if anchors is not None else (),
        data.bev_raster_frames,
        data.bev_raster_interval_frames,
        data.sensor_seed,
        data.store_rollouts,
        anchors.hash if anchors is not None else "",
        labels,
        data.sim,
        future_flow if anchors is not None and future_times_s else "",
        tuple(margin_px),
    )


def prepare_cache(
    source: str | Path,
    cache_root: str | Path,
    data: DataConfig,
    spec: CacheSpec,
    anchors: Anchors | None,
    progress: bool = True,
) -> Path:
    """Build (or finish) the cache of ``source`` for ``spec``; returns its folder."""
    return build_cache(
        source,
        cache_root,
        spec,
        anchors,
        data.anchor_scores,
        data.cache_workers,
        data.cache_backend,
        progress,
    )


# ----------------------------------------------------------------------------------- dataset


class TrainingDataset(Dataset):
    """Items ``(features, targets)`` of a built cache (see the module docstring). Index ``i``
    may exceed ``len``: ``epoch, item = divmod(i, len)`` (:class:`EpochSampler`)."""

    def __init__(
        self,
        cache_dir: str | Path,
        num_sampled: int = 1,
        sampling_seed: int = 0,
        ego_corners: bool = False,
    ):
        self.folder = Path(cache_dir)
        self.ego_corners = ego_corners
        manifest = read_manifest(self.folder)
        self.spec: CacheSpec = manifest["spec"]
        self.num_anchors = int(manifest["num_anchors"])
        self.num_sampled = num_sampled if self.spec.future_times_s else 0
        if self.num_sampled > self.num_anchors:
            raise ValueError(f"num_sampled={num_sampled} exceeds the {self.num_anchors} anchors")
        self.sampling_seed = sampling_seed
        self.parts = [self.folder / p["file"] for p in manifest["parts"]]
        self.index = [
            (k, i) for k, p in enumerate(manifest["parts"]) for i in range(p["num_scenes"])
        ]
        self._handles: dict[int, np.lib.npyio.NpzFile] = {}
        self._pid = os.getpid()

    def __len__(self) -> int:
        return len(self.index)

    def _open(self, part: int) -> np.lib.npyio.NpzFile:
        if os.getpid() != self._pid:  # a forked worker must not share the parent's file offsets
            self._handles, self._pid = {}, os.getpid()
        if part not in self._handles:
            if len(self._handles) >= 4:
                self._handles.pop(next(iter(self._handles))).close()
            self._handles[part] = np.load(self.parts[part], allow_pickle=False)
        return self._handles[part]

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_handles": {}}

    def token(self, i: int) -> str:
        part, row = self.index[i % len(self)]
        return str(self._open(part)["tokens"][row])

    def sampled_anchors(self, epoch: int, item: int) -> np.ndarray:
        """``(S,)`` the anchors whose future BEV item ``item`` supervises in ``epoch``."""
        rng = np.random.default_rng([self.sampling_seed, epoch, item])
        return rng.choice(self.num_anchors, self.num_sampled, replace=False).astype(np.int64)

    def __getitem__(self, i: int) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
        epoch, item = divmod(int(i), len(self))
        part, row = self.index[item]
        z = self._open(part)

        def get(name: str) -> np.ndarray:
            return z[f"{row}/{name}"]

        raw = {"status": get("status"), **{k: get(k) for k in self.spec.inputs}}
        features = decode_inputs(raw, self.spec.input_spec())
        if self.ego_corners:  # the anchors' simulated ego boxes: a model input, no ground truth
            features["anchor_ego_corners"] = torch.from_numpy(get("ego_corners").astype(np.float32))
        targets = {
            "trajectory": torch.from_numpy(get("trajectory")),
            "bev_semantic": torch.from_numpy(get("bev_semantic")),
        }
        if self.num_anchors:
            targets["sim_rewards"] = torch.from_numpy(get("sim_rewards").astype(np.float32))
        if self.num_sampled:
            sampled = self.sampled_anchors(epoch, item)
            base, corners, bev = get("future_base"), get("ego_corners"), self.spec.targets.bev
            if base.ndim == 4:  # reactive futures: one base per anchor
                future = np.concatenate(
                    [stamp_future_bev(base[j], corners[j : j + 1], bev) for j in sampled]
                )
            else:
                future = stamp_future_bev(base, corners[sampled], bev)
            targets["sampled_index"] = torch.from_numpy(sampled)
            targets["future_bev_semantic"] = torch.from_numpy(future)
            if self.spec.future_flow and base.ndim == 4:  # reactive: each anchor's own, sparse
                flow = dense_flows(
                    get("future_flow_index"), get("future_flow")[sampled], base.shape[-2:]
                )
                targets["future_flow"] = torch.from_numpy(flow)  # (S, K, 2, H, W)
            elif self.spec.future_flow:  # the same for every anchor (log-replay agents)
                targets["future_flow"] = torch.from_numpy(get("future_flow").astype(np.float32))
        return features, targets


class EpochSampler(Sampler[int]):
    """Yields ``epoch * n + i`` (see :class:`TrainingDataset`), shuffled per epoch with ``(seed,
    epoch)`` and split across DDP ranks (padded to equal length, like DistributedSampler).
    Lightning calls ``set_epoch``; ranks are read from torch.distributed when it is running."""

    def __init__(self, n: int, shuffle: bool = True, seed: int = 0):
        self.n, self.shuffle, self.seed, self.epoch = n, shuffle, seed, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    @staticmethod
    def _world() -> tuple[int, int]:
        dist = torch.distributed
        if dist.is_available() and dist.is_initialized():
            return dist.get_rank(), dist.get_world_size()
        return 0, 1

    def __len__(self) -> int:
        return -(-self.n // self._world()[1])

    def __iter__(self):
        rank, world = self._world()
        order = np.arange(self.n)
        if self.shuffle:
            order = np.random.default_rng([self.seed, self.epoch]).permutation(self.n)
        total = len(self) * world
        order = np.resize(order, total) if total > self.n else order
        return iter((self.epoch * self.n + order[rank::world]).tolist())
