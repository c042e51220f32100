# Behavioural cloning on the lookahead image (beyond the paper: its future work, "full images as
# inputs"). algos/bc_image.py; docs/deep.md has the results.
method: bc_image
description: >-
  The BC demonstrations (DP labels, soft ties, balanced across classes, 1 % of the (t, SOC)
  states) with each step's lookahead class image pooled on 8x8 blocks (class fraction and
  presence per block, 6 x 13 x 26) through the CNN of ppo_image (16-32 channels, embedding 64)
  and a 32-32 head with two logits. Its model file starts ppo_image with init_model (fine-tuning).
params:
  fraction: 0.01
  balance: true
  ties: soft
  hidden: [32, 32]
  channels: [16, 32]
  embed: 64
  encoder: conv
  pixels: both
  block: [8, 8]
  lr: 0.001
  batch_size: 1024
  epochs: 10
  threads: 1
trainer:
  max_iterations: 4000     # minibatches (a count: reproducible)
  max_seconds: 900         # safety cap only
  eval_every: 1000
  log_every: 100
  select: best_val
  tensorboard: false
quick:
  trainer: {max_iterations: 300, eval_every: 150}
