"""``wote benchmark``: the paper's Table 1 on the embedded synthetic world, end to end.

Stages (each resumable; a re-run skips every stage whose artifacts are complete):

1. data: train / val / test splits under ``DIR/data`` (:func:`wote.world.generate.generate_dataset`,
   seeded by ``seed``);
2. anchors: ``num_anchors`` k-means anchors of the train split (``DIR/anchors/anchors_N.npz``);
3. labels: every train scene x every anchor simulated and scored (``DIR/labels_N``);
4. train: the preset's ego MLP, TransFuser, model-free and WoTE (``DIR/train/<agent>``, each with
   ``done.json`` once :func:`wote.training.trainer.train` has returned; an interrupted run resumes
   from ``last.ckpt``); the training caches are shared under ``DIR/cache``;
5. eval: every row on the test split, NAVSIM-style (one plan a scene, EP against PDM-Closed), with
   the PDM-Closed reference plans computed once (``DIR/eval/pdm_closed_reference.npz``) and shared
   by all rows; per-agent ``scores.csv`` / ``summary.json`` under ``DIR/eval/<agent>``;
6. report: ``DIR/report.md`` with the plots under ``DIR/report``
   (:mod:`wote.experiments.figures.report`).

``DIR/world_model.json`` holds the per-class IoU of the world models' imagined futures against
the simulated ones (:mod:`wote.experiments.imagination`: ``{model: {class: {"2s", "4s"}}}`` for
the selected trajectory of ``wote`` and ``wote_analytic``, and ``<model>/random_anchors``).
``DIR/comparisons.json`` holds the paired per-scene PDMS differences of ``COMPARISONS`` (WoTE vs
model-free, TransFuser and the ego MLP; model-free vs TransFuser) with bootstrap intervals
(:mod:`wote.evaluation.compare`).
``DIR/results.json`` holds ``rows``, the open-loop rows (``{agent, nc, dac, ep, ttc, comfort,
pdms, ...}``, fractions 0-1), and ``closed_loop``, the closed-loop rows (``{agent, ds, sr, rc,
efficiency, comfort}``, :mod:`wote.experiments.closed_loop`); ``DIR/run.json`` holds ``stages``
(wall time of each stage, as measured by the run that did the work, and whether this run skipped
it), the seed and the config. Everything is deterministic given ``seed`` (CPU training is
deterministic). :mod:`wote.experiments.ablate` reuses these stages for the paper's Tables 3-7.
"""

from __future__ import annotations

import json
import shutil
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from wote.core.config import as_current, load_config, save_config, to_dict
from wote.core.io import write_json_atomic, write_npz_atomic, write_text_atomic
from wote.core.types import PLAN_DT_S, Scene, Trajectory, ValidationError
from wote.data.dataset import iter_scenes
from wote.evaluation.agents import Agent, LoggedHuman, make_agent
from wote.evaluation.compare import paired_difference, read_scene_scores
from wote.evaluation.loop import evaluate_planner
from wote.experiments.closed_loop import closed_loop_stage
from wote.experiments.figures.curves import plot_curves
from wote.experiments.figures.report import write_report
from wote.experiments.imagination import world_model_stage
from wote.experiments.layout import Layout, Stages, newer_than
from wote.experiments.tables import result_row, results_csv
from wote.labels.anchor_scores import label_config, score_anchors
from wote.labels.anchors import build_anchors, load_anchors, save_anchors
from wote.scoring.score import EvalConfig, pdm_closed_reference
from wote.training.config import TrainConfig
from wote.training.trainer import train
from wote.world.generate import DatasetConfig, config_hash, generate_dataset

RULE_ROWS = ("human", "constant_velocity", "pdm_closed")
TRAINED = ("ego_mlp", "transfuser", "model_free", "wote", "wote_analytic")
ROWS = (
    "human",
    "constant_velocity",
    "ego_mlp",
    "transfuser",
    "model_free",
    "wote",
    "wote_analytic",
    "pdm_closed",
)
# the paper's claims as paired per-scene comparisons (Table 3: WoTE vs model-free vs TransFuser)
COMPARISONS = (
    ("wote", "model_free"),
    ("wote", "wote_analytic"),
    ("wote_analytic", "model_free"),
    ("wote", "transfuser"),
    ("model_free", "transfuser"),
    ("wote", "ego_mlp"),
)
SPLITS = ("train", "val", "test")
_NOISY = (
    ".*LeafSpec",
    ".*on_after_batch_transfer",
    ".*exists and is not empty",
    ".*litlogger",
    ".*does not have many workers",
    ".*resuming with changed",
)


def read_references(path: str | Path) -> dict[str, Trajectory]:
    """``DIR/eval/pdm_closed_reference.npz`` (tokens ``(S,)``, poses ``(S, 8, 3)``) -> the
    PDM-Closed plan of each test scene by token (the EP normaliser)."""
    with np.load(path) as z:
        return {t: Trajectory(p[None], PLAN_DT_S) for t, p in zip(z["tokens"].tolist(), z["poses"])}


@dataclass(frozen=True)
class BenchmarkConfig:
    """What the benchmark builds. ``preset``: the TrainConfig YAML of every learned agent (a path
    relative to the working directory or to the repository); ``epochs`` 0 keeps the preset's
    ``trainer.max_epochs``; ``train_overrides`` are dotted TrainConfig overrides for all agents."""

    seed: int = 0
    preset: str = "configs/cpu.yaml"
    scenes_train: int = 1024
    scenes_val: int = 96
    scenes_test: int = 384
    num_anchors: int = 256
    workers: int = 2
    epochs: int = 0
    train_overrides: tuple[str, ...] = ()
    rows: tuple[str, ...] = ROWS
    report_scenes: int = 3
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    world_preset: str = ""  # a DatasetConfig YAML replacing `dataset`, e.g. configs/world_v1.yaml
    closed_loop: bool = True  # the closed-loop stage on the quick routes (experiments.closed_loop)
    closed_loop_types: tuple[str, ...] = ()  # route types of that stage ("" = all 22)
    closed_loop_routes: str = "quick"  # "quick": 44 routes; "full": the 220
    evaluation: EvalConfig = field(default_factory=EvalConfig)
    progress: bool = True

    def __post_init__(self) -> None:
        unknown = set(self.rows) - set(ROWS)
        if unknown:
            raise ValueError(f"BenchmarkConfig.rows: unknown {sorted(unknown)}; known {ROWS}")
        if min(self.scenes_train, self.scenes_val, self.scenes_test, self.num_anchors) < 1:
            raise ValueError("BenchmarkConfig: scene counts and num_anchors must be >= 1")


def resolve_preset(preset: str | Path) -> Path:
    """``preset`` as given when it exists, else relative to the repository root."""
    path = Path(preset)
    if path.exists() or path.is_absolute():
        return path
    repo = Path(__file__).resolve().parents[3] / path
    return repo if repo.exists() else path


class Benchmark:
    """The stages over one folder; :func:`run_benchmark` drives them, :mod:`wote.experiments.ablate`
    reuses them with its own variants."""

    def __init__(self, config: BenchmarkConfig, out_dir: str | Path, eval_split: str = "test"):
        """``eval_split``: the split evaluations run on (``val`` for choices made on validation
        data, :mod:`wote.experiments.powered`; their folders are ``DIR/eval/val/...``)."""
        if eval_split not in ("val", "test"):
            raise ValueError(f"eval_split: {eval_split!r} is not val or test")
        self.eval_split = eval_split
        self.config, self.layout = config, Layout(Path(out_dir))
        self.layout.root.mkdir(parents=True, exist_ok=True)
        self.stages = Stages(self.layout.root / "stages.json", config.progress)
        self._scenes: list[Scene] | None = None
        self._references: dict[str, Trajectory] | None = None

    def dataset_config(self) -> DatasetConfig:
        """The world and sampling of the data: ``world_preset`` when given, else ``dataset``."""
        preset = self.config.world_preset
        return (
            load_config(DatasetConfig, resolve_preset(preset), [])
            if preset
            else self.config.dataset
        )

    # ------------------------------------------------------------------ data, anchors, labels
    def ensure_data(self) -> None:
        for split in SPLITS:
            self.ensure_split(split)

    def ensure_split(self, split: str) -> None:
        """Generate one split of the data (or keep it when its size, seed and world match)."""
        c, out = self.config, self.layout.data(split)
        n = {"train": c.scenes_train, "val": c.scenes_val, "test": c.scenes_test}[split]

        def done() -> bool:
            try:
                index = json.loads((out / "index.json").read_text())
            except (OSError, ValueError):
                return False
            got = (index.get("num_scenes"), index.get("seed"), index.get("config_hash"))
            return got == (n, c.seed, config_hash(self.dataset_config()))

        def build() -> None:
            generate_dataset(
                out, split, n, c.seed, c.workers, self.dataset_config(), progress=c.progress
            )

        self.stages.run(f"data/{split}", done, build)

    def ensure_anchors(self, n: int, tag: str = "", seed: int | None = None) -> Path:
        path, c = self.layout.anchors(n, tag), self.config

        def done() -> bool:
            fresh = newer_than(path, self.layout.data_index("train"))
            return fresh and len(load_anchors(path)) == n

        def build() -> None:
            anchors = build_anchors(
                self.layout.data("train"),
                n,
                c.seed if seed is None else seed,
                workers=1,
                progress=c.progress,
            )
            save_anchors(anchors, path)

        self.stages.run(f"anchors/{n}{tag}", done, build)
        return path

    def label_sources(self) -> Path:
        """``DIR/label_sources/{train,val}``: links to the train and val shards, so one anchor
        score folder labels both (the cache looks labels up by token; test is never labelled)."""
        root = self.layout.root / "label_sources"
        for split in ("train", "val"):
            for shard in sorted(self.layout.data(split).glob("shard_*.npz")):
                link = root / split / shard.name
                if not link.exists():
                    link.parent.mkdir(parents=True, exist_ok=True)
                    try:
                        link.symlink_to(Path("..", "..", "data", split, shard.name))
                    except OSError:  # no symlinks here: a copy does the same
                        link.write_bytes(shard.read_bytes())
        return root

    def ensure_labels(self, n: int) -> Path:
        """Anchor scores of the train and val scenes for ``n`` anchors (``DIR/labels_N``), made
        with the evaluation's simulator and scorer (EP over the anchor set)."""
        anchors, out, c = self.ensure_anchors(n), self.layout.labels(n), self.config
        config = label_config(c.evaluation)

        def done() -> bool:
            try:
                manifest = json.loads((out / "manifest.json").read_text())
            except (OSError, ValueError):
                return False
            inputs = (anchors, self.layout.data_index("train"), self.layout.data_index("val"))
            return (
                manifest.get("complete")
                and manifest["anchors_hash"] == load_anchors(anchors).hash
                and as_current(EvalConfig, manifest.get("scorer_config") or {}) == to_dict(config)
                and newer_than(out / "manifest.json", *inputs)
            )

        def build() -> None:
            if (out / "manifest.json").exists():  # labels of another scorer or other anchors
                shutil.rmtree(out)
            score_anchors(
                self.label_sources(), anchors, out, c.workers, "process", config, c.progress
            )

        self.stages.run(f"labels/{n}", done, build)
        return out

    # ------------------------------------------------------------------ training
    def train_config(self, agent: str, n: int | None = None, overrides: tuple[str, ...] = ()):
        """The preset's TrainConfig of ``agent`` on this folder's data (anchors of size ``n``),
        simulating and scoring anchors as the evaluation does."""
        c, lay = self.config, self.layout
        paths = {
            "data.dataset": lay.data("train"),
            "data.val_dataset": lay.data("val"),
            "data.cache_dir": lay.root / "cache",
        }
        if agent in ("wote", "wote_analytic", "model_free"):
            paths["data.anchor_scores"] = self.ensure_labels(n or c.num_anchors)
        items = [f"agent={agent}", f"seed={c.seed}", f"trainer.progress={str(c.progress).lower()}"]
        items += [f"{k}={json.dumps(str(v))}" for k, v in paths.items()]  # quoted for YAML
        if c.epochs:
            items.append(f"trainer.max_epochs={c.epochs}")
        config = load_config(
            TrainConfig, resolve_preset(c.preset), [*items, *c.train_overrides, *overrides]
        )
        data = replace(config.data, scoring=label_config(c.evaluation))
        if data.sim.agents != "log_replay" and data.anchor_scores:  # labels made in the cache
            anchors = self.ensure_anchors(n or c.num_anchors)
            data = replace(data, anchor_scores="", anchors=str(anchors))
        return replace(config, data=data)

    def ensure_trained(
        self, name: str, agent: str, n: int | None = None, overrides: tuple[str, ...] = ()
    ) -> Path:
        """Train (or resume, or skip) one agent; returns its best checkpoint.

        A finished run with the same config is skipped; an unfinished one (no ``done.json``)
        resumes from its last checkpoint; a finished run of another config (e.g. after a change
        of the preset) is trained again from scratch."""
        config, out = self.train_config(agent, n, overrides), self.layout.train(name)
        marker, wanted = out / "done.json", to_dict(config)

        def finished() -> dict | None:
            try:
                return json.loads(marker.read_text())
            except (OSError, ValueError):
                return None

        def done() -> bool:
            info = finished()
            inputs = [self.layout.data_index("train"), self.layout.data_index("val")]
            if config.data.anchor_scores:
                inputs.append(Path(config.data.anchor_scores) / "manifest.json")
            return (
                info is not None
                and as_current(type(config), info["config"]) == wanted
                and newer_than(out / info["checkpoint"], *inputs)
            )

        def fit() -> None:
            if finished() is not None:  # done() was False: another config finished here
                shutil.rmtree(out)  # its checkpoints and logs would mix with the new run's
            with warnings.catch_warnings():
                for pattern in _NOISY:
                    warnings.filterwarnings("ignore", pattern)
                ckpt = train(config, out, resume=True)
            plot_curves(out)
            write_json_atomic(marker, {"checkpoint": ckpt.name, "config": wanted})

        self.stages.run(f"train/{name}", done, fit)
        return out / json.loads(marker.read_text())["checkpoint"]

    # ------------------------------------------------------------------ evaluation
    def eval_name(self, name: str) -> str:
        """Where an evaluation of ``name`` on this instance's split lives, under ``DIR/eval``."""
        return name if self.eval_split == "test" else f"val/{name}"

    def test_scenes(self) -> list[Scene]:
        """The scenes evaluations run on (the test split, or val with ``eval_split='val'``)."""
        if self._scenes is None:
            folder = self.layout.data(self.eval_split)
            items = list(iter_scenes(folder))
            bad = [(t, s) for t, s, _, _ in items if isinstance(s, Exception)]
            if bad:
                raise ValidationError(f"{folder}: cannot read {bad[:3]}")
            self._scenes = [s for _, s, _, _ in items]
        return self._scenes

    def references(self) -> dict[str, Trajectory]:
        """PDM-Closed plans of the test scenes (the EP normaliser), computed once."""
        path = self.layout.eval(self.eval_name("pdm_closed_reference.npz"))
        scenes = self.test_scenes()

        def build() -> None:
            it = tqdm(scenes, desc="PDM-Closed references", disable=not self.config.progress)
            poses = np.stack([pdm_closed_reference(s).poses[0] for s in it])
            write_npz_atomic(path, tokens=np.array([s.token for s in scenes]), poses=poses)

        def done() -> bool:
            if not newer_than(path, self.layout.data_index(self.eval_split)):
                return False
            with np.load(path) as z:
                return z["tokens"].tolist() == [s.token for s in scenes]

        if self._references is None:
            self.stages.run(f"eval/{self.eval_name('pdm_closed_reference')}", done, build)
            self._references = read_references(path)
        return self._references

    def scene_scores(self, name: str) -> dict[str, float]:
        """Per-scene PDMS {token: pdms} of a finished evaluation ``DIR/eval/<name>``."""
        return read_scene_scores(self.layout.eval(self.eval_name(name)) / "scores.csv")

    def ensure_eval(
        self,
        name: str,
        make: Callable[[], Agent | LoggedHuman | None],
        meta: dict | None = None,
        checkpoint: Path | None = None,
    ) -> dict:
        """Evaluate the agent ``make()`` builds on the test split (or read the finished summary;
        a summary older than ``checkpoint``, e.g. after retraining, is redone)."""
        out, config = self.layout.eval(self.eval_name(name)), self.config.evaluation
        reference = self.layout.eval(self.eval_name("pdm_closed_reference.npz"))

        def done() -> bool:
            inputs = [self.layout.data_index(self.eval_split), reference]
            return newer_than(out / "summary.json", *inputs, *([checkpoint] if checkpoint else []))

        def run() -> None:
            table = evaluate_planner(
                [(s.token, s) for s in self.test_scenes()],
                make(),
                config,
                self.references(),
                allow_missing=True,
                progress=self.config.progress,
                desc=f"eval {name}",
            )
            table.write(out, {"agent": name, "config": to_dict(config), **(meta or {})})

        self.stages.run(f"eval/{self.eval_name(name)}", done, run)
        return json.loads((out / "summary.json").read_text())

    def agent_maker(
        self, row: str, ckpts: dict[str, Path]
    ) -> Callable[[], Agent | LoggedHuman | None]:
        if row == "pdm_closed":
            return lambda: None  # the cached reference is the plan
        if row in RULE_ROWS:
            return lambda: make_agent(row)
        return lambda: make_agent(row, ckpts[row])


def compare_rows(bench: Benchmark, rows: tuple[str, ...], seed: int) -> list[dict]:
    """Paired per-scene PDMS differences (:mod:`wote.evaluation.compare`) of the ``COMPARISONS``
    present."""
    return [
        paired_difference(bench.scene_scores(a), bench.scene_scores(b), (a, b), seed=seed).as_dict()
        for a, b in COMPARISONS
        if a in rows and b in rows
    ]


def _run_record(results: dict) -> dict:
    """``run.json``: everything but the rows and comparisons (they have their own files)."""
    skip = ("rows", "comparisons", "closed_loop", "closed_loop_comparisons", "world_model")
    return {k: v for k, v in results.items() if k not in skip}


def run_benchmark(config: BenchmarkConfig, out_dir: str | Path) -> dict:
    """All stages; writes ``results.json`` (rows), ``run.json`` (stage times, seed, config) and
    the report; returns ``{rows, comparisons, stages, seed, config}``."""
    bench = Benchmark(config, out_dir)
    root = bench.layout.root
    save_config(config, root / "benchmark_config.yaml")
    bench.ensure_data()
    bench.ensure_labels(config.num_anchors)
    ckpts = {a: bench.ensure_trained(a, a) for a in TRAINED if a in config.rows}
    bench.references()
    rows = [
        result_row(r, bench.ensure_eval(r, bench.agent_maker(r, ckpts), None, ckpts.get(r)))
        for r in config.rows
    ]
    comparisons = compare_rows(bench, config.rows, config.seed)
    world_model = world_model_stage(bench, ckpts)
    closed = (
        closed_loop_stage(bench, ckpts) if config.closed_loop else {"rows": [], "comparisons": []}
    )
    results = {
        "rows": rows,
        "closed_loop": closed["rows"],
        "closed_loop_comparisons": closed["comparisons"],
        "comparisons": comparisons,
        "world_model": world_model,
        "stages": bench.stages.as_list(),
        "seed": config.seed,
        "config": to_dict(config),
    }
    write_json_atomic(root / "results.json", {"rows": rows, "closed_loop": closed["rows"]})
    write_json_atomic(root / "comparisons.json", comparisons)
    write_json_atomic(root / "run.json", _run_record(results))
    write_text_atomic(root / "results.csv", results_csv(rows))
    if bench.stages.ran or not (root / "report.md").exists():
        start = time.perf_counter()
        write_report(bench, results, ckpts)
        bench.stages.record["report"] = {
            "seconds": round(time.perf_counter() - start, 2),
            "skipped": False,
        }
        write_json_atomic(bench.stages.path, bench.stages.record)
    else:
        bench.stages.record.setdefault("report", {"seconds": None})["skipped"] = True
    bench.stages.seen.append("report")
    results["stages"] = bench.stages.as_list()
    write_json_atomic(root / "run.json", _run_record(results))
    return results
