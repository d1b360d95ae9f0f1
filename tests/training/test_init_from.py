"""Fine-tuning (``trainer.init_from``): a fresh run starts from a checkpoint's weights, and is
refused, naming the file and the field, for another agent, other anchors or other parameters."""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch
from _tiny import make_anchors, tiny_train_config

from wote.core.config import ConfigError
from wote.training.trainer import train

pytestmark = pytest.mark.filterwarnings(
    "ignore::UserWarning", "ignore::DeprecationWarning", "ignore:.*LeafSpec"
)


def _weights(path) -> dict[str, torch.Tensor]:
    return torch.load(path, weights_only=True)["state_dict"]


def _init_from(cfg, path, **optim):
    return replace(
        cfg,
        trainer=replace(cfg.trainer, init_from=str(path)),
        optim=replace(cfg.optim, **optim),
    )


def test_a_fine_tune_starts_from_the_checkpoints_weights(tmp_path):
    cfg = tiny_train_config(tmp_path, agent="ego_mlp")
    train(cfg, tmp_path / "a")
    start = _weights(tmp_path / "a" / "last.ckpt")
    # lr 0: the fine-tune's weights are the weights it started from
    train(_init_from(cfg, tmp_path / "a" / "last.ckpt", lr=0.0), tmp_path / "b")
    tuned = _weights(tmp_path / "b" / "last.ckpt")
    assert all(torch.equal(start[k], tuned[k]) for k in start)
    # without init_from the same seed starts from its random init, not from run a's weights
    train(replace(cfg, optim=replace(cfg.optim, lr=0.0)), tmp_path / "c")
    fresh = _weights(tmp_path / "c" / "last.ckpt")
    assert not all(torch.equal(start[k], fresh[k]) for k in start)


def test_a_fine_tune_may_change_what_changes_no_weights(tmp_path):
    """A WoTE with a setting that changes no parameter (here the evaluation chunk; in use, a fine
    map wider than the one it was trained on) starts from the checkpoint, with its anchors."""
    cfg = tiny_train_config(tmp_path)
    anchors = make_anchors()
    train(cfg, tmp_path / "a", anchors=anchors)
    chunked = replace(cfg, model=replace(cfg.model, eval_chunk=4))
    train(
        _init_from(chunked, tmp_path / "a" / "last.ckpt", lr=0.0), tmp_path / "b", anchors=anchors
    )
    start, tuned = _weights(tmp_path / "a" / "last.ckpt"), _weights(tmp_path / "b" / "last.ckpt")
    learned = [k for k in start if "running_" not in k and "num_batches" not in k]  # not BN stats
    assert len(learned) > 20 and all(torch.equal(start[k], tuned[k]) for k in learned)
    with pytest.raises(ConfigError, match=r"a/last.ckpt: trainer.init_from was trained with other"):
        train(_init_from(cfg, tmp_path / "a" / "last.ckpt"), tmp_path / "d", anchors=anchors[:8])


def test_another_agent_or_other_parameters_are_refused(tmp_path):
    cfg = tiny_train_config(tmp_path, agent="ego_mlp")
    train(cfg, tmp_path / "a")
    ckpt = tmp_path / "a" / "last.ckpt"
    wote = _init_from(tiny_train_config(tmp_path), ckpt)
    with pytest.raises(ConfigError, match=r"holds a 'ego_mlp' agent, not 'wote'"):
        train(wote, tmp_path / "b", anchors=make_anchors())
    wider = replace(cfg, ego_mlp=replace(cfg.ego_mlp, hidden=2 * cfg.ego_mlp.hidden))
    with pytest.raises(ConfigError, match=r"other parameters than this model: .* there, .* here"):
        train(_init_from(wider, ckpt), tmp_path / "c")


def test_a_resume_ignores_init_from(tmp_path):
    cfg = tiny_train_config(tmp_path, agent="ego_mlp")
    train(cfg, tmp_path / "a")
    tuned = _init_from(cfg, tmp_path / "a" / "last.ckpt")
    train(tuned, tmp_path / "b")
    (tmp_path / "a" / "last.ckpt").unlink()  # the file it started from is gone
    more = replace(tuned, trainer=replace(tuned.trainer, max_epochs=2))
    with pytest.warns(UserWarning, match="trainer.max_epochs"):
        train(more, tmp_path / "b")  # resumes from b/last.ckpt
    assert torch.load(tmp_path / "b" / "last.ckpt", weights_only=True)["epoch"] == 1
