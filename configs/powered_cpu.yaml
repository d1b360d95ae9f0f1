# `wote powered --config configs/powered_cpu.yaml --out runs/powered_cpu`: the powered comparison
# (wote.experiments.powered) at the reduced scale that fits a heavily loaded 2-core CPU in about
# 2 hours: 128 train / 32 val / 64 test scenes a data seed, 64 anchors, 2 epochs, a 2-point choice
# grid, Table 6 as 32 vs 64 trajectories on one training seed.
# The full-scale run drops this file (PoweredConfig defaults: the benchmark's 1024 / 96 / 384
# scenes, 256 anchors, the preset's 8 epochs, a 2 x 2 grid) and keeps the arm overrides below.
benchmark:
  scenes_train: 128
  scenes_val: 32
  scenes_test: 64
  num_anchors: 64
  epochs: 2
  closed_loop: false
  progress: false
  # issue 13 item 3, for every arm alike (the BEV loss shapes the encoder that all arms share):
  # the class-weighted BEV focal loss and the learned-upsampling decoder, without which the
  # decoders of this preset draw road and background only
  train_overrides:
    - "loss.bev_class_weights=[1, 1, 1, 1, 5, 10, 10, 20]"
    # the decoded maps (world_model.json, pictures; no loss, no plan): the class weights' shift
    # of the decision half undone, chosen on the val split of data seed 0 (benchmarks/RESULTS.md)
    - "loss.bev_decode_tau=0.5"
    - "model.bev_decoder.upsample=learned"
# issue 13 item 3: the world model told the simulated ego pose
wote_overrides:
  - "model.world_model.ego_pose=simulated"
conv_dilations: [1, 2]
bev_weights: [10.0]
choice_seed: 100
test_seeds: [101, 102]
train_seeds: [0, 1, 2]
num_trajectories: [32]
table6_train_seeds: [0]
