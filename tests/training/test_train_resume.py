"""Resume identity of training: a resumed run refuses another seed, configuration or other data
(naming both), holds its out_dir alone, and a kill -9 loses nothing: resuming gives the weights
of an uninterrupted run (issue 14)."""

from __future__ import annotations

import os
from dataclasses import replace

import pytest
import torch
from _scene import make_scene
from _tiny import tiny_train_config

from _processes import kill_9_when
from wote.core.config import ConfigError, save_config
from wote.data.store import write_shard
from wote.training.trainer import train

pytestmark = pytest.mark.filterwarnings(
    "ignore::UserWarning", "ignore::DeprecationWarning", "ignore:.*LeafSpec"
)


def _mlp(root, epochs: int = 1):
    cfg = tiny_train_config(root, agent="ego_mlp")
    return replace(cfg, trainer=replace(cfg.trainer, max_epochs=epochs))


def _weights(path):
    return torch.load(path, weights_only=True)["state_dict"]


def test_resume_with_another_seed_or_optimiser_is_refused(tmp_path):
    cfg = _mlp(tmp_path)
    train(cfg, tmp_path / "run")
    more = replace(cfg, trainer=replace(cfg.trainer, max_epochs=2))
    with pytest.raises(ConfigError, match=r"seed: 0 there, 1 now"):
        train(replace(more, seed=1), tmp_path / "run")
    with pytest.raises(ConfigError, match=r"optim.lr: 0.0001 there, 0.001 now"):
        train(replace(more, optim=replace(more.optim, lr=1e-3)), tmp_path / "run")
    with pytest.warns(UserWarning, match="resuming with changed trainer.max_epochs"):
        train(more, tmp_path / "run")  # more epochs: the same run, longer
    assert torch.load(tmp_path / "run" / "last.ckpt", weights_only=True)["epoch"] == 1


def test_resume_may_change_how_the_maps_are_drawn(tmp_path):
    cfg = _mlp(tmp_path)
    cfg = replace(cfg, loss=replace(cfg.loss, bev_class_weights=(1.0,) * 7 + (5.0,)))
    train(cfg, tmp_path / "run")
    more = replace(
        cfg,
        trainer=replace(cfg.trainer, max_epochs=2),
        loss=replace(cfg.loss, bev_decode_tau=0.5),  # the decision, not a loss
    )
    with pytest.warns(UserWarning, match="loss.bev_decode_tau"):
        train(more, tmp_path / "run")


def test_resume_on_other_data_at_the_same_path_is_refused(tmp_path):
    cfg = _mlp(tmp_path)
    train(cfg, tmp_path / "run")
    other = [replace(make_scene(speed_mps=20.0 + i), token=f"s{i}") for i in range(3)]
    write_shard(tmp_path / "data" / "a.npz", other)  # same path, same tokens, other scenes
    more = replace(cfg, trainer=replace(cfg.trainer, max_epochs=2))
    with pytest.raises(ConfigError, match=r"cannot resume on other train data: the run started on"):
        train(more, tmp_path / "run")
    train(more, tmp_path / "run", resume=False)  # --fresh starts over on the new data


def test_kill_9_then_resume_gives_the_weights_of_an_uninterrupted_run(tmp_path):
    cfg = _mlp(tmp_path, epochs=15)
    save_config(cfg, tmp_path / "cfg.yaml")
    out = tmp_path / "killed"
    args = ["train", "--config", str(tmp_path / "cfg.yaml"), "--out", str(out)]
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "OMP_NUM_THREADS": "1"}
    kill_9_when(args, (out / "last.ckpt").exists, 180, poll_s=0.01, env=env)
    killed_at = torch.load(out / "last.ckpt", weights_only=True)["epoch"]
    assert killed_at < 14
    train(cfg, out)  # resumes from last.ckpt
    train(cfg, tmp_path / "whole")
    a, b = _weights(out / "last.ckpt"), _weights(tmp_path / "whole" / "last.ckpt")
    assert torch.load(out / "last.ckpt", weights_only=True)["epoch"] == 14
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
