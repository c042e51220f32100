# dtlab reproduce, image input: the learners that see the pooled lookahead image instead of the
# 13/18 features (beyond the paper; docs/deep.md). Kept out of reproduce.yaml because they take most
# of its time for rows below the greedy window. The days, battery, geometry and heuristic thresholds
# are those of reproduce.yaml; the feature rows it reports are the baseline to read these against.
extends: reproduce.yaml
tuned: false
methods: [random, greedy_radar, greedy_window, dqn_image, ppo_image, bc_image, dp]
learned:
  dqn_image: methods/dqn_image.yaml
  ppo_image: methods/ppo_image.yaml
  bc_image: methods/bc_image.yaml
ablations: {}
