"""WoTE: trajectory prediction and online evaluation with a BEV world model (paper Sec. 3).

    features -> BEV state B_t (BEVStateEncoder)
    anchors tau -> TE -> action tokens -> refinement -> tau_hat = tau + offset              (Eq. 1)
    (B_t, a_t^i) -> world model, K recurrent steps -> B_{t+1..t+K}^i, a_{t+1..t+K}^i     (Eq. 2-3)
    reward model -> imitation + NC/DAC/EP/TTC/comfort -> r_final -> argmax               (Eq. 4-5)
    BEV semantic decoder on B_t and on the futures of the supervised subset              (Sec. 3.4)
    (one decoder for both, as the authors; ``future_decoder='separate'``: one for the futures;
    ``bev_decoder.fine``: a fine path beside the tokens, wote.model.fine_bev)

Train vs test (paper Sec. 4.3, wote_spec.md §10): in training the world and reward models score
the *anchors* (the simulation rewards and future BEV targets exist for the anchors), optionally a
random subset of ``train_num_anchors`` per sample that always holds the supervised
``sampled_index`` and the anchor nearest to the expert (the WTA winner). At test time all N anchors
are refined, the refined trajectories are re-encoded by the shared TE and scored
(``eval_trajectories="anchors"`` scores the anchors instead, paper Table 6 row 1). The output
trajectory is the refined trajectory with the highest final reward. The authors' agent-detection
head (zero loss weight, wote_spec.md §7.3) is not built.

Simulated ego boxes (``world_model.ego_pose = "simulated"`` or ``world_model.kind = "analytic"``):
the future ego is where the simulator takes it, ``(B, M, K, 4, 2)`` box corners. For the anchors
they come in as ``features['anchor_ego_corners'] (B, N, K, 4, 2)`` (the training cache holds
them); for the refined trajectories at test time, ``forward(simulate_ego=...)`` is called on them
(:class:`wote.evaluation.learned.LearnedAgent` passes the evaluation's simulator).
``score_anchors=True`` scores the anchors in eval mode too (validation, which has no simulator).

Cross-anchor context at test time (issue 13, item 4): the trajectory encoder and the refinement
decoder attend across the M trajectories, and training scores ``train_num_anchors`` of them.
``eval_chunk`` > 0 scores the N test trajectories in chunks of that size (a fixed random partition,
seed 0), so every trajectory sees as many others as in training; the imitation softmax is still
over all N.

Anchors (N, T, 3) come in as a tensor and are a non-persistent buffer: they are not in the state
dict, so save them beside the checkpoint (the simulation-reward labels depend on them).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor, nn

from wote.model.analytic import AnalyticWorldModel
from wote.model.backbones import BEVEncoderConfig, BEVStateEncoder
from wote.model.bev_decoder import BEVDecoderConfig, BEVSemanticDecoder, build_fine_perception
from wote.model.fine_bev import FinePerception, narrowed
from wote.model.layers import trajectory_distance
from wote.model.resnet import LoadReport, load_torchvision_state_dict
from wote.model.reward import RewardConfig, RewardModel, final_reward
from wote.model.trajectory import TrajectoryConfig, TrajectoryEncoder, TrajectoryRefinement
from wote.model.world_model import BEVWorldModel, WorldModelConfig, splat_tokens

SimulateEgo = Callable[[Tensor], Tensor]  # trajectories (B, M, T, 3) -> corners (B, M, K, 4, 2)


@dataclass(frozen=True)
class WoTEConfig:
    d_model: int = 256  # c
    tokens_hw: tuple[int, int] = (8, 8)  # (h, w) of the BEV state
    encoder: BEVEncoderConfig = field(default_factory=BEVEncoderConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    world_model: WorldModelConfig = field(default_factory=WorldModelConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    bev_decoder: BEVDecoderConfig = field(default_factory=BEVDecoderConfig)
    train_num_anchors: int = 0  # anchors scored per sample in training; 0 = all
    eval_trajectories: str = "refined"  # "refined" | "anchors": what is scored at test time
    eval_chunk: int = 0  # > 0: score the test trajectories in chunks of this size (item 4)
    # "shared": one BEV decoder for the current map and the futures (the authors'); "separate":
    # the futures get their own decoder of the same config (issue 13: does decoding uncertain
    # futures keep the shared decoder from drawing vehicles at t0?)
    future_decoder: str = "shared"


@dataclass(frozen=True)
class WoTEOutput:
    """M = N at test time, ``train_num_anchors`` in training; S supervised futures, K steps."""

    trajectory: Tensor  # (B, T, 3) the chosen refined trajectory
    chosen_index: Tensor  # (B,) position of the chosen one among the M
    refined_trajectories: Tensor  # (B, M, T, 3) anchors + offsets (Eq. 1)
    anchors: Tensor  # (B, M, T, 3)
    anchor_index: Tensor  # (B, M) indices into the N anchors
    evaluated_trajectories: Tensor  # (B, M, T, 3) what the world and reward models scored
    offset_im_logits: Tensor  # (B, M) refinement decoder's imitation score (auxiliary)
    im_logits: Tensor  # (B, M) imitation reward logits (softmax over M)
    sim_logits: Tensor  # (B, M, 5) NC, DAC, EP, TTC, comfort logits (sigmoid)
    final_reward: Tensor  # (B, M) Eq. 4
    bev_logits: Tensor | None = None  # (B, L, H, W) current BEV semantics
    future_bev_logits: Tensor | None = None  # (B, S, K, L, H, W) for targets['sampled_index']
    future_flow: Tensor | None = None  # (B, S, K, 2, H, W) the fine path's flow, pixels
    future_flow_motion: str = "backward"  # on the futures' pixels, or "forward": the current's
    sampled_position: Tensor | None = None  # (B, S) positions of sampled_index among the M


class WoTE(nn.Module):
    def __init__(self, cfg: WoTEConfig, anchors: Tensor):
        super().__init__()
        if cfg.future_decoder not in ("shared", "separate"):
            raise ValueError(f"future_decoder: {cfg.future_decoder!r} not shared | separate")
        if cfg.eval_trajectories not in ("refined", "anchors"):
            raise ValueError(
                f"eval_trajectories: expected 'refined' or 'anchors', got {cfg.eval_trajectories!r}"
            )
        self.cfg = cfg
        c, hw = cfg.d_model, cfg.tokens_hw
        self.register_buffer("anchors", torch.empty(0), persistent=False)
        self.set_anchors(anchors)
        self.bev_encoder = BEVStateEncoder(cfg.encoder, c, hw)
        extent = self.bev_encoder.extent_m
        self.status_encoding = nn.Linear(cfg.trajectory.status_dim, c)
        self.trajectory_encoder = TrajectoryEncoder(cfg.trajectory, c)
        self.refinement = TrajectoryRefinement(cfg.trajectory, c)
        wm = cfg.world_model
        self.world_model: BEVWorldModel | AnalyticWorldModel | None = None
        if wm.enabled and wm.kind == "analytic":
            target = cfg.bev_decoder.target_extent_m
            self.world_model = AnalyticWorldModel(wm, c, hw, extent, target)
        elif wm.enabled:
            self.world_model = BEVWorldModel(wm, c, hw, extent)
        num_states = cfg.world_model.num_steps + 1 if cfg.world_model.enabled else 1
        self.reward_model = RewardModel(cfg.reward, c, num_states, hw)
        self.bev_decoder = BEVSemanticDecoder(cfg.bev_decoder, c, hw, extent)
        self.future_bev_decoder: BEVSemanticDecoder | None = None  # None: the shared one
        if cfg.future_decoder == "separate":
            self.future_bev_decoder = BEVSemanticDecoder(cfg.bev_decoder, c, hw, extent)
        self.future_pos_embedding = nn.Parameter(torch.randn(hw[0] * hw[1], c))
        self.fine_perception: FinePerception | None = None
        if cfg.bev_decoder.fine.enabled:
            if cfg.bev_decoder.fine.ego_box and wm.enabled and not self.needs_ego_boxes:
                raise ValueError("bev_decoder.fine.ego_box needs world_model.ego_pose: simulated")
            self.fine_perception = build_fine_perception(cfg.encoder, cfg.bev_decoder)

    def set_anchors(self, anchors: Tensor | np.ndarray) -> None:
        """Replace the trajectory anchors (N, T, 3); N may differ from training (paper Table 6)."""
        anchors = torch.as_tensor(anchors, dtype=torch.float32)
        t = self.cfg.trajectory.num_poses
        if anchors.ndim != 3 or anchors.shape[1:] != (t, 3):
            raise ValueError(f"anchors: expected shape (N, {t}, 3), got {tuple(anchors.shape)}")
        self.anchors = anchors.to(self.anchors.device)

    @property
    def needs_ego_boxes(self) -> bool:
        """Whether the evaluated trajectories need their simulated ego boxes."""
        wm = self.cfg.world_model
        return wm.enabled and (wm.kind == "analytic" or wm.ego_pose == "simulated")

    def load_image_encoder_weights(self, state_dict: dict[str, Tensor]) -> LoadReport:
        """Load torchvision-format ResNet weights (e.g. ImageNet) into the camera branch."""
        encoder = self.bev_encoder.encoder
        if not hasattr(encoder, "image_encoder"):
            raise ValueError(f"encoder {self.cfg.encoder.kind!r} has no image branch")
        return load_torchvision_state_dict(encoder.image_encoder, state_dict)

    def num_parameters(self, trainable_only: bool = True) -> int:
        return sum(p.numel() for p in self.parameters() if p.requires_grad or not trainable_only)

    def encode_scene(self, features: dict[str, Tensor]) -> Tensor:
        """Input features -> BEV state B_t, (B, h*w, c). A raster drawn wider for the fine path
        (``bev_decoder.fine.margin_px``) is read inside its margins."""
        margin = self.cfg.bev_decoder.fine.margin_px
        if self.fine_perception is not None and self.fine_perception.key == "bev_raster":
            features = {**features, "bev_raster": narrowed(features["bev_raster"], margin)}
        return self.bev_encoder(features)

    def select_anchors(self, batch: int, targets: dict[str, Tensor] | None) -> Tensor:
        """(B, M) anchor indices: all at test time; a random subset per sample in training that
        always holds targets['sampled_index'] and the anchor nearest to targets['trajectory']."""
        n, m = self.anchors.shape[0], self.cfg.train_num_anchors
        all_index = torch.arange(n, device=self.anchors.device).expand(batch, n)
        if not self.training or m <= 0 or m >= n:
            return all_index
        score = torch.rand(batch, n, device=self.anchors.device)  # random fill
        required = torch.zeros(batch, n, dtype=torch.bool, device=score.device)
        if targets is not None and "sampled_index" in targets:
            required.scatter_(1, targets["sampled_index"].long(), True)
        if targets is not None and "trajectory" in targets:
            winner = trajectory_distance(self.anchors[None], targets["trajectory"]).argmin(1)
            required.scatter_(1, winner[:, None], True)
        if int(required.sum(1).max()) > m:
            raise ValueError(
                f"train_num_anchors={m} is smaller than the anchors that must be "
                f"scored ({int(required.sum(1).max())})"
            )
        score = score + 2.0 * required
        return score.topk(m, dim=1).indices.sort(dim=1).values

    def imagine_and_reward(
        self,
        bev: Tensor,
        action: Tensor,
        trajectories: Tensor,
        ego_corners: Tensor | None = None,
        analytic_base: Tensor | None = None,
    ) -> tuple[list[Tensor], Tensor, Tensor]:
        """World model + reward model for M trajectories per sample.

        bev (B, hw, c), action (B, M, c), trajectories (B, M, T, 3), the simulated ego boxes
        ego_corners (B, M, K, 4, 2) when ``needs_ego_boxes``, the analytic model's
        analytic_base (B, K, H, W) -> states K+1 x (B*M, hw, c), im_logits (B, M), sim (B, M, 5)
        """
        b, m, c = action.shape
        bev_rep = bev[:, None].expand(-1, m, -1, -1).reshape(b * m, -1, c)  # (B*M, hw, c)
        action = action.reshape(b * m, c)
        traj = trajectories.reshape(b * m, *trajectories.shape[2:])
        corners = None if ego_corners is None else ego_corners.float().flatten(0, 1)
        if isinstance(self.world_model, AnalyticWorldModel):
            if corners is None or analytic_base is None:
                raise ValueError("the analytic world model needs ego_corners and analytic_base")
            states, actions = self.world_model(bev_rep, action, analytic_base, corners)
        elif self.world_model is not None:
            future_xy = corners.mean(2) if self.needs_ego_boxes else None  # (B*M, K, 2)
            states, actions = self.world_model(bev_rep, action, traj, future_xy)
        else:  # model-free: the reward model sees only (B_t, a_t)
            if self.cfg.world_model.ego_splat:
                origin = traj.new_zeros(b * m, 2)
                extent = self.bev_encoder.extent_m
                bev_rep = splat_tokens(bev_rep, action, origin, self.cfg.tokens_hw, extent)
            states, actions = [bev_rep], [action]
        im_logits, sim_logits = self.reward_model(states, actions)
        return states, im_logits.view(b, m), sim_logits.view(b, m, -1)

    def propose(
        self, bev: Tensor, status_token: Tensor, anchors: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """Trajectory prediction (Eq. 1): bev (B, hw, c), status (B, c), anchors (B, M, T, 3)
        -> action tokens (B, M, c), refined trajectories (B, M, T, 3), offset scores (B, M)."""
        action = self.trajectory_encoder(anchors, status_token)  # (B, M, c)
        offset, offset_im_logits = self.refinement(action, bev)
        return action, anchors + offset, offset_im_logits

    def score(
        self,
        bev: Tensor,
        status_token: Tensor,
        anchors: Tensor,
        action: Tensor,
        refined: Tensor,
        inputs: dict[str, Tensor | SimulateEgo | None],
    ) -> tuple[Tensor, Tensor | None, list[Tensor], Tensor, Tensor]:
        """Trajectory evaluation: training scores the anchors (their action tokens are reused);
        test time re-encodes and scores the refined trajectories (or the anchors, by config).
        ``inputs``: 'anchor_corners' (B, M, K, 4, 2) of these anchors, 'simulate_ego',
        'analytic_base', 'score_anchors' (see the module docstring).
        -> evaluated (B, M, T, 3), the ego boxes the world model was given (B, M, K, 4, 2) or
        None, states K+1 x (B*M, hw, c), im (B, M), sim logits (B, M, 5)."""
        corners = inputs.get("anchor_corners")
        if self.training or self.cfg.eval_trajectories == "anchors" or inputs["score_anchors"]:
            evaluated = anchors
        else:  # TE with shared weights on the refined trajectories (Sec. 3.2)
            evaluated = refined
            action = self.trajectory_encoder(refined, status_token)
            simulate = inputs.get("simulate_ego")
            if self.needs_ego_boxes and simulate is None:
                raise ValueError(
                    "this world model needs simulate_ego to score refined trajectories"
                )
            corners = simulate(refined) if self.needs_ego_boxes else None
        if self.needs_ego_boxes and corners is None:
            raise ValueError("this world model needs features['anchor_ego_corners']")
        base = inputs.get("analytic_base")
        states, im_logits, sim_logits = self.imagine_and_reward(
            bev, action, evaluated, corners, base
        )
        return evaluated, corners, states, im_logits, sim_logits

    def forward(
        self,
        features: dict[str, Tensor],
        targets: dict[str, Tensor] | None = None,
        *,
        return_bev: bool | None = None,
        simulate_ego: SimulateEgo | None = None,
        score_anchors: bool = False,
    ) -> WoTEOutput:
        """features: 'ego_status' (B, 8) plus the encoder's inputs ('camera', 'lidar' or
        'bev_raster'), and where the world model needs them 'anchor_ego_corners' (B, N, K, 4, 2)
        and 'analytic_future' (B, K, H, W). targets (optional): 'trajectory' and
        'sampled_index' steer the training subset; 'sampled_index' (B, S) selects the futures to
        decode (in eval mode, the futures of whatever ``eval_trajectories`` scores). BEV maps are
        decoded when ``return_bev`` (default: in training or when targets are given).
        ``simulate_ego`` / ``score_anchors``: see the module docstring."""
        return_bev = (self.training or targets is not None) if return_bev is None else return_bev
        bev = self.encode_scene(features)  # (B, hw, c)
        b = bev.shape[0]
        status_token = self.status_encoding(features["ego_status"].float())  # (B, c)
        index = self.select_anchors(b, targets)  # (B, M)
        inputs = {
            "simulate_ego": simulate_ego,
            "analytic_base": features.get("analytic_future"),
            "score_anchors": score_anchors,
        }
        chunks = self._chunks(index.shape[1])
        parts = [
            self._propose_score(bev, status_token, index[:, c], features, inputs) for c in chunks
        ]
        order = torch.cat(chunks).argsort()  # back to the order of index
        (anchors, refined, offset_im_logits, evaluated, im_logits, sim_logits) = (
            torch.cat([p[j] for p in parts], dim=1)[:, order] for j in range(6)
        )
        states = [  # K+1 x (B*M, hw, c)
            torch.cat([p[6][j].view(b, -1, *p[6][j].shape[1:]) for p in parts], 1)[
                :, order
            ].flatten(0, 1)
            for j in range(len(parts[0][6]))
        ]
        corners = None  # (B, M, K, 4, 2): the ego boxes the futures were imagined for
        if parts[0][7] is not None:
            corners = torch.cat([p[7] for p in parts], dim=1)[:, order]
        reward = final_reward(im_logits, sim_logits, self.cfg.reward.weights)  # (B, M), Eq. 4
        chosen = reward.argmax(dim=1)  # (B,)
        trajectory = refined[torch.arange(b, device=refined.device), chosen]  # (B, T, 3)

        bev_logits = future_logits = future_flow = position = fine = None
        if return_bev and self.fine_perception is not None:
            fine = self.fine_perception(features)  # (B, C_f, H, W)
        if return_bev:
            bev_logits = self.bev_decoder(bev, fine)  # (B, L, H, W)
        if return_bev and targets is not None and "sampled_index" in targets:
            position = self._positions(index, targets["sampled_index"].long())  # (B, S)
            if isinstance(self.world_model, BEVWorldModel):
                prior = features.get("analytic_flow")
                current = None  # the current map's classes, moved along the flow (move_classes)
                if self.cfg.bev_decoder.fine.move_classes:
                    current = bev_logits.detach().softmax(dim=1)
                future = self.decode_futures(states[1:], position, fine, corners, prior, current)
                future_logits, future_flow = future if future is not None else (None, None)
        return WoTEOutput(
            trajectory=trajectory,
            chosen_index=chosen,
            refined_trajectories=refined,
            anchors=anchors,
            anchor_index=index,
            evaluated_trajectories=evaluated,
            offset_im_logits=offset_im_logits,
            im_logits=im_logits,
            sim_logits=sim_logits,
            final_reward=reward,
            bev_logits=bev_logits,
            future_bev_logits=future_logits,
            future_flow=future_flow,
            future_flow_motion=self.cfg.bev_decoder.fine.motion,
            sampled_position=position,
        )

    def _chunks(self, m: int) -> list[Tensor]:
        """Positions (among the M scored) of each chunk: one chunk in training or without
        ``eval_chunk``; else a fixed random partition into chunks of ``eval_chunk``."""
        device, size = self.anchors.device, self.cfg.eval_chunk
        if self.training or size <= 0 or size >= m:
            return [torch.arange(m, device=device)]
        perm = torch.randperm(m, generator=torch.Generator().manual_seed(0)).to(device)
        return list(perm.split(size))

    def _propose_score(
        self,
        bev: Tensor,
        status_token: Tensor,
        index: Tensor,
        features: dict[str, Tensor],
        inputs: dict,
    ) -> tuple:
        """Refinement and evaluation of the anchors ``index`` (B, M) -> anchors, refined,
        offset scores, evaluated, im logits, sim logits (each (B, M, ...)), the states and the
        ego boxes (B, M, K, 4, 2) or None."""
        anchors = self.anchors[index]  # (B, M, T, 3)
        action, refined, offset_im_logits = self.propose(bev, status_token, anchors)
        if "anchor_ego_corners" in features:
            all_corners = features["anchor_ego_corners"]  # (B, N, K, 4, 2)
            rows = torch.arange(index.shape[0], device=index.device)[:, None]
            inputs = {**inputs, "anchor_corners": all_corners[rows, index]}
        evaluated, corners, states, im_logits, sim_logits = self.score(
            bev, status_token, anchors, action, refined, inputs
        )
        return (
            anchors,
            refined,
            offset_im_logits,
            evaluated,
            im_logits,
            sim_logits,
            states,
            corners,
        )

    def decode_futures(
        self,
        futures: list[Tensor],
        position: Tensor,
        fine: Tensor | None = None,
        corners: Tensor | None = None,
        prior: Tensor | None = None,
        current: Tensor | None = None,
    ) -> tuple[Tensor, Tensor | None] | None:
        """Future states K x (B*M, hw, c), positions (B, S), the fine map (B, C_f, H, W), the
        ego boxes (B, M, K, 4, 2), the flow prior (B, K, 2, H, W) pixels (``fine.flow_prior``)
        and the current map's class probabilities (B, L, H, W) (``fine.move_classes``) when the
        decoder has a fine path -> logits (B, S, K, L, H, W) and the fine path's flow
        (B, S, K, 2, H, W) in pixels (None without one)."""
        if not futures:  # world model off: nothing to decode
            return None
        b, s = position.shape
        k, (bm, hw, c) = len(futures), futures[0].shape
        rows = torch.arange(b, device=position.device)[:, None]
        fut = torch.stack(futures, dim=1).view(b, bm // b, k, hw, c)[rows, position]
        tokens = (fut + self.future_pos_embedding).reshape(b * s * k, hw, c)  # (B*S*K, hw, c)
        decoder = self.bev_decoder if self.future_bev_decoder is None else self.future_bev_decoder
        if fine is not None:  # the decoder shares each sample's fine map among its S*K futures
            corners = None if corners is None else corners[rows, position].flatten(0, 2)
        if prior is not None:  # the same forecast for each of a scene's S futures
            if prior.shape[1] != k:
                raise ValueError(f"features['analytic_flow']: {prior.shape[1]} times for {k} steps")
            prior = prior[:, None].expand(b, s, *prior.shape[1:]).flatten(0, 2)
        logits, flow = decoder.decode(tokens, fine, corners, True, prior, current)
        flow = None if flow is None else flow.view(b, s, k, *flow.shape[1:])
        return logits.view(b, s, k, *logits.shape[1:]), flow

    @staticmethod
    def _positions(index: Tensor, sampled: Tensor) -> Tensor:
        match = index[:, None, :] == sampled[:, :, None]  # (B, S, M)
        if not bool(match.any(-1).all()):
            raise ValueError("targets['sampled_index'] holds anchors that were not scored")
        return match.float().argmax(-1)
