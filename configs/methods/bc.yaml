# Behavioural cloning of the DP expert (paper Algorithm 4, MLP of Table 1).
method: bc
description: >-
  Demonstrations: each (t, SOC) of the training days kept with probability `fraction`, balanced
  across the three classes; labels = the DP expert's action, 0.5 where both actions are optimal
  (ties: soft). MLP 13-32-16-8-4-1 (ReLU, sigmoid), BCE loss, Adam. Acting: deterministic
  (p >= 0.5), chosen on the validation days over the paper's stochastic a ~ Bernoulli(p), which is
  reported beside it in configs/sweeps/fig6_bc_fraction.yaml.
params:
  fraction: 0.01
  balance: true
  ties: soft               # off (DP table as is) | sample | soft
  features: default        # default (13) | presence (7)
  hidden: [32, 16, 8, 4]
  lr: 0.002
  weight_decay: 0.0
  batch_size: 2048
  epochs: 30               # upper bound; trainer.max_iterations stops the full cloud run first
  stochastic: false        # true = the paper's a ~ Bernoulli(p)
  eval_seed: 0
trainer:
  max_iterations: 4000     # minibatches (a count, not seconds, so a run is reproducible)
  max_seconds: 900         # safety cap only
  eval_every: 1000         # minibatches between validation evaluations (the net at tie states is
                           # noisy from one checkpoint to the next: validation picks among them)
  log_every: 100
  select: best_val
quick:
  params: {fraction: 0.02}
  trainer: {max_iterations: 1500, eval_every: 750}
