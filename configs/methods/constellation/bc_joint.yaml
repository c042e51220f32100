# Behavioural cloning of the oracle's joint plan (docs/constellation.md). algos/variants/constellation/bc_joint.py.
method: bc_joint
description: >-
  The oracle's best joint plan of each training day (the lower bound's) is replayed through the
  world; each satellite's 16-dim observation, with the 5 rich look-ahead columns of its own track
  after it (where the next target of each class lies in the view; chosen on validation days:
  docs/constellation.md), is recorded where it may sample, labelled with the plan's action, and
  copied twice at a uniformly drawn SOC labelled by the plan's table there. Balanced (as many off
  as sample labels), 20 % of the sample-labelled states. IPPO's shared actor (MultiAgentMLP
  21-64-64-2, tanh), cross-entropy, Adam 2e-3, minibatches of 2,048; greedy at evaluation.
  Checkpoints every 500 minibatches, the best on the validation days kept.
params:
  features: rich           # default: the world's 16-float observation alone
  hidden: 64
  depth: 2
  fraction: 0.2
  soc_copies: 2
  lr: 0.002
  batch_size: 2048
  epochs: 200              # upper bound; trainer.max_iterations stops the run first (50 stopped storm's 3
                           # training days at 1,350 minibatches: validation 90.86 vs 91.30 at 200)
  threads: 1
trainer:
  max_iterations: 3000     # minibatches (a count, so a run is reproducible)
  max_seconds: 1200        # safety cap only
  eval_every: 500
  log_every: 100
  select: best_val
quick:
  trainer: {max_iterations: 400, eval_every: 200}
