"""End-to-end training on a handful of scenes: train, resume (bit-identical to an uninterrupted
run), checkpoint round trip, load_agent, the baselines, config checks and the presets."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch
from _scene import make_scene
from _tiny import make_anchors, tiny_train_config

from wote.cli import main
from wote.core.config import ConfigError, load_config, to_dict
from wote.core.observation import observe
from wote.core.types import Trajectory
from wote.evaluation.learned import load_agent
from wote.experiments.figures.curves import plot_curves
from wote.experiments.figures.imagination import plot_imagination
from wote.experiments.imagination import world_model_iou
from wote.model import (
    BEVDecoderConfig,
    BEVEncoderConfig,
    BEVRasterEncoderConfig,
)
from wote.model.fine_bev import FineBEVConfig
from wote.training.config import TrainConfig, check_config
from wote.training.module import AgentModule
from wote.training.trainer import TrainingData, resolve_anchors, train

REPO = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.filterwarnings(
    "ignore::UserWarning", "ignore::DeprecationWarning", "ignore:.*LeafSpec"
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> TrainConfig:
    return tiny_train_config(tmp_path_factory.mktemp("train"))


def epochs(cfg: TrainConfig, n: int) -> TrainConfig:
    return replace(cfg, trainer=replace(cfg.trainer, max_epochs=n))


def test_train_resume_matches_an_uninterrupted_run(tiny, tmp_path):
    anchors = make_anchors()
    best = train(epochs(tiny, 2), tmp_path / "a", anchors=anchors)
    assert best == tmp_path / "a" / "best.ckpt"
    assert plot_curves(tmp_path / "a") == tmp_path / "a" / "curves.png"
    for name in ("last.ckpt", "config.yaml", "metrics.csv", "curves.png"):
        assert (tmp_path / "a" / name).exists(), name
    header = (tmp_path / "a" / "metrics.csv").read_text().splitlines()[0]
    for term in ("traj", "im", "offset_im", "sim", "bev", "future_bev", "total"):
        assert f"train/{term}_epoch" in header and f"val/{term}" in header, term
    assert "val/ade_m" in header
    train(epochs(tiny, 1), tmp_path / "b", anchors=anchors)
    train(epochs(tiny, 2), tmp_path / "b")  # resumes from last.ckpt, anchors from it
    a = torch.load(tmp_path / "a" / "last.ckpt", weights_only=True)
    b = torch.load(tmp_path / "b" / "last.ckpt", weights_only=True)
    assert a["epoch"] == b["epoch"] == 1
    for k, v in a["state_dict"].items():
        assert torch.equal(v, b["state_dict"][k]), k
    rows = (tmp_path / "b" / "metrics.csv").read_text().splitlines()[1:]
    assert {r.split(",")[0] for r in rows} >= {"0", "1"}  # both runs' epochs, merged

    agent = load_agent(tmp_path / "a" / "last.ckpt", expected_agent="wote")
    plan = agent.plan(observe(make_scene()))
    assert isinstance(plan, Trajectory) and plan.poses.shape == (1, 8, 3)
    out = agent.output(observe(make_scene()))
    assert out.refined_trajectories.shape == (1, len(anchors), 8, 3)  # all anchors at test time
    with pytest.raises(ConfigError, match="model"):  # a resume with another model is refused
        train(replace(epochs(tiny, 3), model=replace(tiny.model, d_model=16)), tmp_path / "a")


def test_checkpoint_round_trip_gives_the_same_outputs(tiny, tmp_path):
    L.seed_everything(1)
    anchors = resolve_anchors(tiny, make_anchors())
    module = AgentModule(to_dict(tiny), anchors.poses)
    data = TrainingData(tiny, anchors, Path(tiny.data.cache_dir))
    trainer = L.Trainer(
        max_epochs=1,
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        use_distributed_sampler=False,
    )
    trainer.fit(module, datamodule=data)
    trainer.save_checkpoint(tmp_path / "m.ckpt")
    agent = load_agent(tmp_path / "m.ckpt")
    scene = make_scene(speed_mps=7.0)
    features = agent.features([observe(scene)])
    module.eval()
    with torch.no_grad():
        expected = module.model(features)
    got = agent.output(observe(scene))
    for name in ("trajectory", "final_reward", "refined_trajectories", "sim_logits"):
        assert torch.equal(getattr(got, name), getattr(expected, name)), name
    torch.testing.assert_close(agent.module.anchors, torch.as_tensor(anchors.poses))


@pytest.mark.parametrize("agent", ["model_free", "transfuser", "ego_mlp", "wote_bev_raster"])
def test_other_agents_train_and_drive(tiny, tmp_path, agent):
    cfg = replace(tiny, agent=agent, data=replace(tiny.data, val_dataset=""))
    if agent == "wote_bev_raster":  # the privileged encoder: 2 past BEV frames as input
        raster = BEVRasterEncoderConfig(in_channels=16, channels=(8, 16))
        encoder = BEVEncoderConfig(kind="bev_raster", bev_raster=raster)
        agent = "wote"
        cfg = replace(
            cfg,
            agent=agent,
            model=replace(cfg.model, encoder=encoder),
            data=replace(cfg.data, bev_raster_frames=2),
        )
    ckpt = train(
        cfg, tmp_path, anchors=None if cfg.agent in ("transfuser", "ego_mlp") else make_anchors()
    )
    assert ckpt.name == "best.ckpt"  # monitored on train/total_epoch without validation data
    plan = load_agent(ckpt, expected_agent=agent).plan(observe(make_scene()))
    assert plan.poses.shape == (1, 8, 3) and np.all(np.isfinite(plan.poses))


def flow_config(
    cfg: TrainConfig,
    weight: float = 0.1,
    motion: str = "backward",
    prior: str = "none",
    move_classes: bool = False,
    margin_px: tuple[int, int, int, int] = (0, 0, 0, 0),
) -> TrainConfig:
    """``cfg`` with the fine path (simulated ego pose) and its flow supervised."""
    m = cfg.model
    fine = FineBEVConfig(  # moved classes come with the residual head that adds them
        channels=2,
        motion=motion,
        flow_prior=prior,
        move_classes=move_classes,
        residual=move_classes,
        margin_px=margin_px,
    )
    decoder = replace(m.bev_decoder, upsample="learned", fine=fine)
    model = replace(
        m, bev_decoder=decoder, world_model=replace(m.world_model, ego_pose="simulated")
    )
    return replace(cfg, model=model, loss=replace(cfg.loss, future_flow_weight=weight))


@pytest.mark.parametrize(
    ("motion", "prior", "move_classes", "margin"),
    [
        ("backward", "none", False, (0, 0, 0, 0)),
        ("forward", "none", False, (0, 0, 0, 0)),
        ("forward", "constant_velocity", True, (4, 0, 0, 0)),  # the fine map 8 m wider behind
    ],
)
def test_supervised_flow_trains_on_cached_targets(
    tiny, tmp_path, motion, prior, move_classes, margin
):
    tiny = replace(tiny, data=replace(tiny.data, val_dataset=""))
    cfg = flow_config(tiny, motion=motion, prior=prior, move_classes=move_classes, margin_px=margin)
    data = TrainingData(cfg, resolve_anchors(cfg, make_anchors()), tmp_path / "cache")
    data.prepare_data()
    data.setup()
    features, targets = data.sets["train"][0]
    assert targets["future_flow"].shape == (2, 2, 16, 32)  # (K, 2, H, W), the world model's K
    assert torch.isfinite(targets["future_flow"]).any()
    assert ("analytic_flow" in features) == (prior != "none")
    if prior != "none":  # the prior is the observation's forecast, on the fine map's grid
        assert features["analytic_flow"].shape == (2, 2, 16 + margin[0] + margin[1], 32)
    ckpt = train(cfg, tmp_path / "run", anchors=make_anchors())
    header = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0]
    assert "train/future_flow_epoch" in header
    scene = make_scene()  # the lead car 10 m ahead, 1 m left: on the 2 m pixels' centres
    scene = replace(scene, agents=replace(scene.agents, xy_m=scene.agents.xy_m - [20.0, -1.0]))
    agent = load_agent(ckpt)
    flow = world_model_iou(agent, [scene], num_random=2)["flow"]
    assert set(flow) >= {"vehicle_epe_m", "vehicle_zero_flow_epe_m"}
    assert flow["vehicle_zero_flow_epe_m"]["2s"] > 0  # the lead car moves
    plot_imagination(scene, agent, {"wote": agent.plan(observe(scene))}, tmp_path / "flow.png")
    assert (tmp_path / "flow.png").stat().st_size > 0  # with the flow's arrows
    with pytest.raises(ConfigError, match="future_flow_weight"):
        check_config(replace(cfg, model=tiny.model))  # no fine path to supervise


def test_config_checks_name_the_fields(tiny):
    bad = replace(
        tiny, data=replace(tiny.data, features=replace(tiny.data.features, lidar_seq_len=2))
    )
    with pytest.raises(ConfigError, match="lidar_channels"):
        check_config(bad)
    bad = replace(tiny, model=replace(tiny.model, bev_decoder=BEVDecoderConfig()))
    with pytest.raises(ConfigError, match="output_size"):
        check_config(bad)
    with pytest.raises(ConfigError, match="agent"):
        check_config(replace(tiny, agent="nope"))
    prior = FineBEVConfig(motion="forward", flow_prior="constant_velocity")  # no fine path
    decoder = replace(tiny.model.bev_decoder, fine=prior)
    with pytest.raises(ConfigError, match="flow_prior"):
        check_config(replace(tiny, model=replace(tiny.model, bev_decoder=decoder)))
    decoder = replace(tiny.model.bev_decoder, fine=FineBEVConfig(move_classes=True))
    with pytest.raises(ConfigError, match="move_classes"):
        check_config(replace(tiny, model=replace(tiny.model, bev_decoder=decoder)))
    wide = FineBEVConfig(channels=2, motion="forward", margin_px=(20, 0, 0, 0))  # 40 m behind
    decoder = replace(tiny.model.bev_decoder, fine=wide)
    with pytest.raises(ConfigError, match="margin_px.*reaches past"):  # the LiDAR covers 32 m
        check_config(replace(tiny, model=replace(tiny.model, bev_decoder=decoder)))


def test_cpu_preset_file_and_cpu_config_are_the_same_model():
    from wote.model import cpu_config

    cfg = load_config(TrainConfig, REPO / "configs" / "cpu.yaml", ["data.dataset=x"])
    assert cfg.model == cpu_config()  # benchmarks/latency.py times cpu_config()


def test_check_config_refuses_more_tokens_than_the_bev_map_has():
    cfg = load_config(TrainConfig, REPO / "configs" / "cpu.yaml", ["data.dataset=x"])
    check_config(cfg)  # 128 px LiDAR / 16 = 8 x 8 tokens
    coarse = ["data.dataset=x", "model.encoder.transfuser.lidar_last_stride=2"]
    with pytest.raises(ConfigError, match="BEV map is 4 x 4.*last stride to 1"):
        check_config(load_config(TrainConfig, REPO / "configs" / "cpu.yaml", coarse))
    fine = [*coarse, "model.tokens_hw=[4, 4]"]
    check_config(load_config(TrainConfig, REPO / "configs" / "cpu.yaml", fine))


@pytest.mark.parametrize("preset", ["cpu.yaml", "paper.yaml"])
def test_presets_load_and_are_consistent(preset):
    cfg = load_config(TrainConfig, REPO / "configs" / preset, ["data.dataset=x"])
    check_config(cfg)
    if preset == "paper.yaml":
        assert cfg.trainer.batch_size * cfg.trainer.devices == 128
        assert cfg.trainer.strategy == "ddp" and cfg.optim.lr == 1e-4 and cfg.model.d_model == 256
        assert cfg.data.features.camera.height_px == 256 and cfg.data.features.pixels_per_m == 4


def test_wote_train_command_trains_resumes_and_feeds_wote_eval(tiny, tmp_path, capsys):
    from wote.core.config import save_config

    save_config(replace(tiny, data=replace(tiny.data, val_dataset="")), tmp_path / "tiny.yaml")
    run = ["train", "--agent", "ego_mlp", "--config", str(tmp_path / "tiny.yaml")]
    assert main([*run, "--out", str(tmp_path / "m")]) == 0
    assert "trained ego_mlp" in capsys.readouterr().out
    first = torch.load(tmp_path / "m" / "last.ckpt", weights_only=True)
    assert main([*run, "--out", str(tmp_path / "m"), "--set", "trainer.max_epochs=2"]) == 0
    resumed = torch.load(tmp_path / "m" / "last.ckpt", weights_only=True)
    assert (first["epoch"], resumed["epoch"]) == (0, 1)  # the second run went on from the first
    ckpt = tmp_path / "m" / "best.ckpt"
    data = ["--data", tiny.data.dataset, "--out", str(tmp_path / "eval"), "--no-progress"]
    assert main(["eval", "--agent", "ego_mlp", "--checkpoint", str(ckpt), *data]) == 0
    assert (tmp_path / "eval" / "summary.json").exists()
    bf16 = ["eval", "--agent", "ego_mlp", "--checkpoint", str(ckpt), "--precision", "bf16"]
    bf16 += ["--data", tiny.data.dataset, "--out", str(tmp_path / "eval_bf16"), "--no-progress"]
    assert main(bf16) == 0
    assert json.loads((tmp_path / "eval_bf16" / "config.json").read_text())["precision"] == "bf16"
    assert main([*run, "--out", str(tmp_path / "x"), "--set", "trainer.max_epochs=0"]) == 2
    assert "max_epochs" in capsys.readouterr().err  # a bad config is a named error
