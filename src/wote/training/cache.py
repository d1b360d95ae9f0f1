"""The feature/target cache behind :class:`wote.training.dataset.TrainingDataset`.

Sensor simulation costs ~40 ms a scene and the anchor rollouts ~10 ms; a cached item loads in about
a millisecond. Format ``wote.training_cache`` v1: ``<root>/<dataset>-<key>/manifest.json`` and one
npz per source file under ``parts/`` (same relative path). The key hashes the :class:`CacheSpec`
(feature, target, simulation and scorer configs, model inputs, future times, anchors hash, label
source) and the dataset identity (its ``index.json`` bytes, else its resolved path); a part also
records its source file's size and mtime and is rebuilt when they change. Parts are written
atomically and finished ones skipped, so an interrupted build resumes; ``workers`` > 1 builds
parts in parallel (:func:`wote.core.parallel.run_tasks`).

Part keys: ``format``, ``format_version``, ``key``, ``source``, ``source_fingerprint``, ``tokens
(M,)``, ``skipped_tokens`` / ``skipped_reasons`` (scenes that could not be used, e.g. a future
shorter than 4 s; also listed in the manifest), and per scene ``"{i}/{name}"``:

* inputs (no ground truth, :func:`wote.features.inputs.encode_inputs` of the scene's observation):
  ``status (8,)`` float32; ``camera (3, H, W)`` uint8 = x * 255 and ``lidar (C, G, G)`` uint8 =
  x * hist_max_per_pixel (float32 when that is not lossless); ``bev_raster (F, H, W)`` uint8;
  ``analytic_future (K, H, W)`` uint8 (the analytic world model's input, ``wote_analytic``),
  ``analytic_flow (K, 2, H, W)`` float16 (the fine path's constant-velocity motion prior);
* targets: ``trajectory (8, 3)`` float32, ``bev_semantic (H, W)`` uint8; with anchors
  ``sim_rewards (N, 5)`` float32 (NC, DAC, EP, TTC, comfort), ``future_base (K, H, W)`` uint8 (map
  and logged objects at each future time, t0 frame, no ego), ``ego_corners (N, K, 4, 2)`` float64
  (each anchor's simulated ego box at those times) and ``rollout_poses (N, 41, 3)`` float32 (the
  simulated rear-axle poses, scene frame; only with ``store_rollouts``); with
  ``future_flow`` (its motion) also ``future_flow (K, 2, H, W)`` float16
  (:mod:`wote.labels.future_flow`).

:func:`wote.labels.future_bev.stamp_future_bev` (base + corners of the sampled anchors) gives
exactly :func:`wote.features.bev.future_bev_maps` of their rollouts, without storing N maps a
scene. With reactive agents (``spec.sim.agents = "idm"``, :mod:`wote.labels.reactive`) the labels
are scored here against each anchor's own agents, ``future_base`` is ``(N, K, H, W)`` and the
forward ``future_flow`` is sparse: ``future_flow_index (P,)`` int32 (the grid pixels the t0 objects
cover) and ``future_flow (N, K, 2, P)`` float16 (:func:`wote.labels.reactive.future_flows`).

Shape letters: N anchors, S sampled anchors, K future times, F raster frames, M scenes.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wote.core.config import from_dict, to_dict
from wote.core.io import write_json_atomic, write_npz_atomic
from wote.core.observation import observe
from wote.core.parallel import run_tasks, skip_done
from wote.core.types import Scene, Trajectory, ValidationError
from wote.data.dataset import scene_files
from wote.data.readers.scene_json import load_scene_json
from wote.data.store import read_shard
from wote.features.inputs import ANALYTIC_INPUTS, InputSpec, encode_inputs
from wote.features.transfuser import TransfuserFeatureConfig
from wote.labels.anchor_scores import (
    REWARD_INDEX,
    REWARD_METRICS,
    check_label_config,
    load_anchor_scores,
)
from wote.labels.anchors import Anchors
from wote.labels.future_bev import future_bev_parts
from wote.labels.future_flow import future_flow
from wote.labels.reactive import (
    FutureAgentsConfig,
    anchor_agents,
    future_bases,
    future_flows,
    score_with_agents,
)
from wote.labels.targets import TargetConfig, build_targets
from wote.scoring.score import EvalConfig, score_scene, simulate_plans

CACHE_FORMAT, CACHE_VERSION = "wote.training_cache", 1


# CacheSpec fields added after caches were built, with their defaults as to_dict gives them: left
# out of the key at the default, so that the caches built before them keep their keys
LATE_FIELDS = {"margin_px": [0, 0, 0, 0]}


@dataclass(frozen=True)
class CacheSpec:
    """Everything that determines the cached arrays (hashed into the cache key)."""

    features: TransfuserFeatureConfig
    targets: TargetConfig
    scoring: EvalConfig
    inputs: tuple[str, ...]  # subset of INPUTS the model reads (ego status always)
    future_times_s: tuple[float, ...]  # () = no future targets
    bev_raster_frames: int = 1
    bev_raster_interval_frames: int = 5
    sensor_seed: int = 0
    store_rollouts: bool = True
    anchors_hash: str = ""  # "" = no anchors: no sim rewards, no futures
    labels: str = ""  # "computed" or "precomputed:<anchor scores folder>"
    sim: FutureAgentsConfig = field(default_factory=FutureAgentsConfig)  # the other agents
    future_flow: str = ""  # "" | backward | forward: the futures' flow targets (labels.future_flow)
    margin_px: tuple[int, int, int, int] = (0, 0, 0, 0)  # wider bev_raster / analytic_flow

    def input_spec(self) -> InputSpec:
        """How the model's inputs are built (the part of the spec inference needs too)."""
        return InputSpec(
            self.features,
            self.targets.bev,
            self.inputs,
            self.bev_raster_frames,
            self.bev_raster_interval_frames,
            self.sensor_seed,
            self.future_times_s if ANALYTIC_INPUTS & set(self.inputs) else (),
            self.margin_px,
        )


# ----------------------------------------------------------------------------------- cache build


@dataclass(frozen=True)
class _PartTask:
    source: str
    out: str
    key: str
    fingerprint: str
    spec: CacheSpec
    anchors: np.ndarray | None  # (N, T, 3)
    rewards: dict[str, np.ndarray] | None  # token -> (N, 5), precomputed labels


def source_files(source: str | Path) -> list[Path]:
    """The scene files of ``source``: a file itself; a folder's ``*.npz`` shards (recursively;
    sidecar JSONs of the generator are not scenes; a dataset is checked against its index), or
    its scene JSONs when it has no shards."""
    return scene_files(source)


def _fingerprint(path: Path) -> str:
    st = path.stat()
    return f"{st.st_size}:{st.st_mtime_ns}"


def _read_scenes(path: Path) -> list[Scene]:
    return [load_scene_json(path)[0]] if path.suffix == ".json" else read_shard(path)


def _source_tokens(path: Path) -> list[str]:
    if path.suffix == ".json":
        return [load_scene_json(path)[0].token]
    with np.load(path, allow_pickle=False) as z:
        return z["tokens"].tolist()


def _scene_arrays(scene: Scene, task: _PartTask) -> dict[str, np.ndarray]:
    spec = task.spec
    out = encode_inputs(observe(scene), spec.input_spec())
    targets = build_targets(scene, spec.targets)
    out["trajectory"] = targets.trajectory.astype(np.float32)
    out["bev_semantic"] = targets.bev_semantic_map.astype(np.uint8)
    if task.anchors is None:
        return out
    plans = Trajectory(task.anchors.astype(np.float64))
    states = simulate_plans(scene, plans, spec.scoring.sim)  # (N, 41, 11)
    if spec.sim.agents != "log_replay":  # reactive futures: each anchor with its own agents
        return {**out, **_reactive_arrays(scene, states, spec)}
    if task.rewards is not None:
        if scene.token not in task.rewards:
            raise ValidationError(f"Scene[{scene.token}]: no anchor scores")
        out["sim_rewards"] = task.rewards[scene.token]
    else:  # the anchor-label path of wote.labels.anchors: evaluation scorer, EP over the anchor set
        result = score_scene(scene, plans, spec.scoring)
        out["sim_rewards"] = np.stack([getattr(result, m) for m in REWARD_METRICS], -1).astype(
            np.float32
        )
    if spec.future_times_s:
        out["future_base"], out["ego_corners"] = future_bev_parts(
            scene, states, spec.future_times_s, spec.targets.bev, spec.scoring.sim.dt_s
        )
    if spec.future_times_s and spec.future_flow:
        flow = future_flow(scene, spec.future_times_s, spec.targets.bev, spec.future_flow)
        out["future_flow"] = flow.astype(np.float16)
    if spec.store_rollouts:
        out["rollout_poses"] = states[..., :3].astype(np.float32)
    return out


def _reactive_arrays(scene: Scene, states: np.ndarray, spec: CacheSpec) -> dict[str, np.ndarray]:
    """Labels and future BEV parts with each anchor's reactive agents
    (:mod:`wote.labels.reactive`): ``future_base`` is then ``(N, K, H, W)``, one per anchor."""
    agents = anchor_agents(scene, states, spec.sim)
    scores = score_with_agents(scene, states, agents, spec.scoring)
    out = {"sim_rewards": np.stack([scores[m] for m in REWARD_METRICS], -1).astype(np.float32)}
    if spec.future_times_s:
        _, out["ego_corners"] = future_bev_parts(
            scene, states, spec.future_times_s, spec.targets.bev, spec.scoring.sim.dt_s
        )
        out["future_base"] = future_bases(
            scene, agents, spec.future_times_s, spec.targets.bev, spec.scoring.sim.dt_s
        )
    if spec.future_times_s and spec.future_flow:  # forward (build_cache refuses backward)
        out["future_flow_index"], values = future_flows(
            scene, agents, spec.future_times_s, spec.targets.bev, spec.scoring.sim.dt_s
        )
        out["future_flow"] = values.astype(np.float16)
    if spec.store_rollouts:
        out["rollout_poses"] = states[..., :3].astype(np.float32)
    return out


def _build_part(task: _PartTask) -> dict:
    """Cache every scene of one source file; unusable scenes are recorded, not dropped silently."""
    arrays: dict[str, np.ndarray] = {}
    tokens, skipped = [], {}
    for scene in _read_scenes(Path(task.source)):
        try:
            items = _scene_arrays(scene, task)
        except (ValidationError, ValueError) as e:
            skipped[scene.token] = str(e)
            continue
        arrays.update({f"{len(tokens)}/{k}": v for k, v in items.items()})
        tokens.append(scene.token)
    write_npz_atomic(
        Path(task.out),
        format=np.array(CACHE_FORMAT),
        format_version=np.array(CACHE_VERSION),
        key=np.array(task.key),
        source=np.array(task.source),
        source_fingerprint=np.array(task.fingerprint),
        tokens=np.array(tokens, str).reshape(-1),
        skipped_tokens=np.array(list(skipped), str).reshape(-1),
        skipped_reasons=np.array(list(skipped.values()), str).reshape(-1),
        **arrays,
    )
    return {"scenes": len(tokens), "skipped": skipped}


def _part_header(path: str) -> dict | None:
    """A part's scalar fields, or None when it is missing, truncated or foreign."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) != CACHE_FORMAT or int(z["format_version"]) != CACHE_VERSION:
                return None
            return {
                k: z[k]
                for k in (
                    "key",
                    "source_fingerprint",
                    "tokens",
                    "skipped_tokens",
                    "skipped_reasons",
                )
            }
    except (OSError, ValueError, KeyError, EOFError):
        return None


def cache_path(source: str | Path, cache_root: str | Path, spec: CacheSpec) -> tuple[Path, str]:
    """(cache folder, full key) of ``source`` under ``cache_root``; builds nothing."""
    source = Path(source)
    index = source / "index.json"
    identity = (
        hashlib.sha256(index.read_bytes()).hexdigest() if index.is_file() else str(source.resolve())
    )
    spec_dict = to_dict(spec)
    for name, default in LATE_FIELDS.items():  # at its default a later field leaves the key be
        if spec_dict.get(name) == default:
            del spec_dict[name]
    blob = json.dumps(
        {"format_version": CACHE_VERSION, "spec": spec_dict, "dataset": identity}, sort_keys=True
    )
    key = hashlib.sha256(blob.encode()).hexdigest()
    return Path(cache_root) / f"{source.resolve().name}-{key[:12]}", key


def build_cache(
    source: str | Path,
    cache_root: str | Path,
    spec: CacheSpec,
    anchors: Anchors | None = None,
    anchor_scores: str | Path = "",
    workers: int = 1,
    backend: str = "process",
    progress: bool = True,
) -> Path:
    """Cache ``source`` (a dataset folder, shard or scene JSON); resumable. Returns the folder."""
    if (anchors is None) != (spec.anchors_hash == ""):
        raise ValueError("build_cache: pass the anchors whose hash the spec holds")
    if anchors is not None and anchors.hash != spec.anchors_hash:
        raise ValueError("build_cache: the anchors differ from those the spec was made with")
    if spec.future_flow not in ("", "forward") and spec.sim.agents != "log_replay":
        raise ValidationError(
            f"CacheSpec.future_flow={spec.future_flow!r} with sim.agents={spec.sim.agents!r}: "
            "reactive agents' flow targets are built for the forward motion only"
        )
    if anchors is not None and spec.labels.startswith("precomputed"):
        check_label_config(anchor_scores, spec.scoring)
        if spec.sim.agents != "log_replay":
            raise ValidationError(
                f"data.sim.agents={spec.sim.agents!r}: anchor labels are scored in the cache "
                f"with each anchor's own agents; leave data.anchor_scores empty ({anchor_scores})"
            )
    folder, key = cache_path(source, cache_root, spec)
    root = Path(source) if Path(source).is_dir() else Path(source).parent
    files = source_files(source)
    tasks = []
    for f in files:
        rel = f.relative_to(root)
        out = folder / "parts" / (rel if f.suffix == ".npz" else rel.with_name(rel.name + ".npz"))
        tasks.append(_PartTask(str(f), str(out), key, _fingerprint(f), spec, None, None))

    def is_done(t: _PartTask) -> bool:
        h = _part_header(t.out)
        return (
            h is not None and str(h["key"]) == key and str(h["source_fingerprint"]) == t.fingerprint
        )

    todo, done = skip_done(tasks, is_done)
    if todo:  # the folder is being (re)built: readers must not trust an old manifest meanwhile
        (folder / "manifest.json").unlink(missing_ok=True)
    precomputed = bool(todo) and anchors is not None and spec.labels.startswith("precomputed")
    tokens = {t.source: _source_tokens(Path(t.source)) for t in todo} if precomputed else {}
    rewards: dict[str, np.ndarray] = {}
    if precomputed:
        wanted = [k for t in todo for k in tokens[t.source]]
        scores = load_anchor_scores(anchor_scores, wanted, anchors, allow_missing=True)
        rewards = {k: s[list(REWARD_INDEX)].T.copy() for k, s in scores.items()}  # (N, 5)
    poses = None if anchors is None else anchors.poses
    todo = [
        _PartTask(
            t.source,
            t.out,
            key,
            t.fingerprint,
            spec,
            poses,
            {k: rewards[k] for k in tokens[t.source] if k in rewards} if precomputed else None,
        )
        for t in todo
    ]
    desc = f"training cache ({len(done)} done)" if done else "training cache"
    for _ in run_tasks(_build_part, todo, workers, backend, desc, unit="file", progress=progress):
        pass
    parts, skipped = [], {}
    for t in tasks:
        h = _part_header(t.out)
        if h is None or str(h["key"]) != key:
            raise ValidationError(f"{t.out}: cache part missing or foreign after the build")
        skipped.update(dict(zip(h["skipped_tokens"].tolist(), h["skipped_reasons"].tolist())))
        parts.append(
            {
                "file": str(Path(t.out).relative_to(folder)),
                "source": t.source,
                "num_scenes": len(h["tokens"]),
            }
        )
    if skipped:
        warnings.warn(
            f"{folder}: {len(skipped)} scene(s) skipped (see manifest.json), e.g. "
            f"{next(iter(skipped.items()))}",
            stacklevel=2,
        )
    write_json_atomic(
        folder / "manifest.json",
        {
            "format": CACHE_FORMAT,
            "format_version": CACHE_VERSION,
            "key": key,
            "dataset": str(source),
            "spec": to_dict(spec),
            "num_anchors": 0 if anchors is None else len(anchors),
            "parts": parts,
            "num_scenes": sum(p["num_scenes"] for p in parts),
            "skipped": skipped,
            "complete": True,
        },
    )
    return folder


def read_manifest(folder: str | Path) -> dict:
    """The manifest of a complete cache folder (errors name the file and the field)."""
    path = Path(folder) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValidationError(
            f"{path}: cannot read the cache manifest (build it first): {e}"
        ) from e
    if (manifest.get("format"), manifest.get("format_version")) != (CACHE_FORMAT, CACHE_VERSION):
        raise ValidationError(f"{path}: field 'format' is not {CACHE_FORMAT} v{CACHE_VERSION}")
    if not manifest.get("complete"):
        raise ValidationError(f"{path}: field 'complete' is false; run build_cache again")
    manifest["spec"] = from_dict(CacheSpec, manifest["spec"], f"{path}: spec")
    return manifest
