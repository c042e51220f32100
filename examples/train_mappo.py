"""Train MAPPO on the constellation env with plain torchrl, the way torchrl's multi-agent PPO tutorial does.

A stand-alone torchrl client: the env comes from ``dtlab.envs.make_env(..., variant="constellation")``
and the training uses only torchrl's pieces (``Collector``, ``MultiAgentMLP`` actor with shared
parameters and a centralised critic, ``ProbabilisticActor`` with a ``MaskedCategorical``,
``ClipPPOLoss`` with ``("agents", ...)`` keys and GAE). The last line printed is
``percent_of_upper_bound: XX.XX`` on the evaluation days (the oracle's upper bound: the sum of each
satellite's single-satellite DP optimum, from ``dtlab.algos.variants.constellation.bounds``).

    python examples/train_mappo.py --frames 200000 --scenario storm
    python examples/train_mappo.py --frames 4096 --quick            # smoke test
    python examples/train_mappo.py --frames 400000 --quick --scenario cloud --local-critic   # the recipe

Each satellite trains on its own reward (``--shared-reward`` for the team's) from an initial policy
that samples with probability 0.1. Measured on the quick cloud pair (seed 0, test days, 400k
frames): 91.0 % of the upper bound with ``--local-critic`` (IPPO, the tutorial's ``mappo=False``)
and with the centralised critic, which has one head per agent under own rewards (with one head
shared by the agents it settled near "sample whenever allowed", 72.6 %; docs/constellation.md).
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tensordict.nn import TensorDictModule  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402
from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor  # noqa: E402
from torchrl.objectives import ClipPPOLoss, ValueEstimators  # noqa: E402

from dtlab.envs import make_env  # noqa: E402
from common import add_constellation_recipe_args, rarely_sampling_, recipe_formation  # noqa: E402  (examples/common.py)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=200_000, help="env steps of all rows (each with N agents)")
    ap.add_argument("--scenario", default="storm", choices=["cloud", "storm"])
    ap.add_argument("--quick", action="store_true", help="the quick benchmark's short days")
    ap.add_argument("--local-critic", action="store_true", help="each agent's critic reads its own observation (IPPO)")
    add_constellation_recipe_args(ap)
    args = ap.parse_args()
    formation = dict(variant="constellation", **recipe_formation(ap, args))
    lags = formation["lags"]
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)

    env = make_env(args.scenario, batch_size=32, quick=args.quick, horizon=1000, start_soc="random", seed=args.seed,
                   reward_scale=0.01, shared_reward=args.shared_reward, **formation)
    n_obs = env.observation_spec["agents", "observation"].shape[-1]
    actor_net = MultiAgentMLP(n_agent_inputs=n_obs, n_agent_outputs=2, n_agents=env.n_agents, centralised=False,
                              share_params=True, depth=2, num_cells=64, activation_class=nn.Tanh)
    last = actor_net.params[max(actor_net.params.keys(), key=int)]  # the shared MLP's last layer
    rarely_sampling_(last["weight"], last["bias"], args.init_sample_prob)
    policy = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[("agents", "observation")], out_keys=[("agents", "logits")]),
        in_keys={"logits": ("agents", "logits"), "mask": ("agents", "action_mask")}, out_keys=[env.action_key],
        distribution_class=MaskedCategorical, return_log_prob=True, log_prob_key=("agents", "sample_log_prob"))
    # a centralised MultiAgentMLP with shared parameters gives every agent the same value: right for
    # the team reward, wrong when each agent earns its own (then each gets its own head)
    critic = TensorDictModule(
        MultiAgentMLP(n_agent_inputs=n_obs, n_agent_outputs=1, n_agents=env.n_agents, centralised=not args.local_critic,
                      share_params=args.local_critic or args.shared_reward,
                      depth=2, num_cells=64, activation_class=nn.Tanh),
        in_keys=[("agents", "observation")], out_keys=[("agents", "state_value")])
    loss = ClipPPOLoss(policy, critic, clip_epsilon=0.2, entropy_coeff=0.003, normalize_advantage=False)
    loss.set_keys(reward=env.reward_key, action=env.action_key, sample_log_prob=("agents", "sample_log_prob"),
                  value=("agents", "state_value"), done=("agents", "done"), terminated=("agents", "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.995, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), 1e-3)

    fpb = 32 * 64
    collector = Collector(env, policy, frames_per_batch=fpb, total_frames=max(args.frames, fpb))
    for data in collector:
        with torch.no_grad():
            loss.value_estimator(data, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
        flat = data.reshape(-1)
        for _ in range(4):
            for idx in torch.randperm(flat.numel()).split(512):
                out = loss(flat[idx])
                (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
                nn.utils.clip_grad_norm_(loss.parameters(), 10.0)
                optim.step()
                optim.zero_grad()
        collector.update_policy_weights_()
    collector.shutdown()

    # evaluation: the greedy policy on every evaluation day, whole, against the oracle's upper bound
    from dtlab.algos.variants.constellation.bounds import DayFormation, single_optima
    from dtlab.envs.benchmark import load_benchmark
    from dtlab.envs.variants.constellation import ConstellationOptions

    ev = make_env(args.scenario, mode="eval", split=args.eval_split, quick=args.quick, **formation)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = ev.rollout(ev.max_steps, policy, break_when_any_done=False)
    team = td["next", "agents", "reward"][..., 0, 0].sum(-1).double()  # the team reward (every agent holds it)
    c = ConstellationOptions(len(lags), tuple(lags), tuple([0] * len(lags)))
    bench = load_benchmark(args.scenario, quick=args.quick)
    days = bench.split(args.eval_split)
    upper = np.array([sum(single_optima(DayFormation.of(d.scene, d.tables, c))) for d in days])
    pct = 100.0 * team.numpy() / upper
    for d, p in zip(days, pct):
        print(f"{d.name}: {p:.2f} % of the upper bound")
    print(f"percent_of_upper_bound: {pct.mean():.2f}")


if __name__ == "__main__":
    main()
