# Behavioural cloning of the eclipse DP expert: the base BC (paper Algorithm 4, MLP of Table 1) on the
# rich feature set (docs/eclipse.md). `dtlab train --config bc --variant eclipse` takes this file.
method: bc
description: >-
  As configs/methods/bc.yaml (balanced, ties labelled 0.5, MLP of Table 1, deterministic acting),
  on 2 % of the (t, SOC) states and the rich features: the 13 BC features, the eclipse
  timeline's illumination and steps to the next transition, and the 5 look-ahead columns of DQN
  and PPO (steps to the next target of each class within the 73 steps the view holds whole, and
  their shares): 20 inputs. Chosen on the validation days over the 15 default inputs and 1 %
  (storm, mean of 3 seeds: 93.3 -> 96.0 % of the eclipse optimum; docs/eclipse.md).
params:
  fraction: 0.02
  balance: true
  ties: soft
  features: rich           # default (13) | presence (7) | rich (18); + the timeline's 2 extras
  hidden: [32, 16, 8, 4]
  lr: 0.002
  weight_decay: 0.0
  batch_size: 2048
  epochs: 30
  stochastic: false
  eval_seed: 0
trainer:
  max_iterations: 8000     # 30 epochs of the storm's 3 days stop it first (7,680 minibatches)
  max_seconds: 900
  eval_every: 500
  log_every: 100
  select: best_val
quick:
  params: {fraction: 0.04}
  trainer: {max_iterations: 1500, eval_every: 750}
