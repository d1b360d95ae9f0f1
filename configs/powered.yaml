# `wote powered --config configs/powered.yaml --out runs/powered`: the powered comparison at the
# benchmark's full scale (1024 train / 384 test scenes a data seed, 256 anchors, the preset's 8
# epochs; a 192-scene val split so the choice is made on more than 96 scenes). About 10 h on a
# 2-core CPU (12 choice runs, 18 test runs, 12 Table 6 runs); every stage resumes.
benchmark:
  scenes_val: 192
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
bev_weights: [10.0, 2.0]
choice_seed: 100
test_seeds: [101, 102]
train_seeds: [0, 1, 2]
num_trajectories: [64, 128]
