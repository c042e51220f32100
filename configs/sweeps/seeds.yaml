# Five seeds of every learned method whose training depends on its seed, on the full benchmark
# (error bars the paper lacks). About an hour on 2 cores; `dtlab reproduce` trains 3 seeds of the
# same methods (Table 3's "sd seeds" column).
description: five seeds of every seeded learned method (full benchmark)
base: {config: reproduce, scenario: [cloud, storm]}
grid:
  method: [bc, qlearning_egreedy, dqn_features, ppo_features, dqn_image, ppo_image]
  seed: [0, 1, 2, 3, 4]
