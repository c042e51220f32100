# MAPPO in the constellation variant: one policy shared by the satellites, a centralised critic
# (algos/mappo.py, docs/constellation.md).
method: mappo
description: >-
  torchrl MultiAgentMLP actor (shared parameters) on each satellite's 16-float observation and the 5
  rich look-ahead columns of its own track (features: rich; validation over 3 seeds, IPPO cloud /
  storm 95.73 / 89.84 against 94.64 / 88.67 without, MAPPO 93.60 / 91.44 against 93.13 / 89.89) with a
  MaskedCategorical over off / sample, a centralised MultiAgentMLP critic on every agent's
  observation, ClipPPOLoss with ("agents", ...) keys and GAE on the per-agent team reward, shaped with each
  agent's value of charge (the base PPO's recipe: gamma 0.99, normalised advantages, entropy 0.01)
  with twice its batch: 256 rows and 1.2 M agent-steps (chosen on validation days over 3 seeds:
  storm 89.89 against 83.07 with 128 rows and 0.6 M, cloud 93.13 against 92.81;
  docs/constellation.md has the ablation).
params:
  hidden: 64
  depth: 2
  num_envs: 256
  steps_per_batch: 64
  horizon: 2000
  start_soc: random
  gamma: 0.99
  lmbda: 0.95
  lr: 0.001
  reward_scale: 0.01
  clip_epsilon: 0.2
  entropy_coeff: 0.01
  critic_coeff: 0.5
  epochs: 4
  minibatch_size: 1024
  normalize_advantage: true
  features: rich               # the observation and the rich look-ahead columns of the satellite's own track
  init_sample_prob: 0.1
  shaping: value_of_charge     # each agent's reward + gamma g(SOC') - g(SOC) of its own charge
  threads: 1
trainer:
  max_frames: 1200000          # agent-steps
  max_seconds: 1200        # a safety cap: the frame budget ends the run (240 s cut runs on a loaded machine)
  eval_every: null
  eval_every_frames: 400000
  log_every: 5
  select: best_val
quick:
  trainer: {max_frames: 16384, eval_every_frames: 16384, max_seconds: 30}
