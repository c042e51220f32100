"""Train PPO on the dynamic-targeting env with plain torchrl, then evaluate it against the DP optimum.

A stand-alone torchrl client: it uses only the public env factory ``dtlab.envs.make_env``, dtlab's
``RichFeatures`` transform and torchrl's own pieces (``Collector``, ``ProbabilisticActor`` with a
``MaskedCategorical`` policy, ``ValueOperator``, ``GAE``, ``ClipPPOLoss``). Nothing from dtlab's
``algos`` package is used.

    python examples/train_ppo.py --quick                        # the default budget on the quick days
    python examples/train_ppo.py --frames 4096 --quick          # smoke test (CI)

Hyperparameters: those of the shipped ``configs/methods/ppo_features.yaml`` (what ``dtlab train
--config ppo_features`` trains; each has a flag to override it), except its reward shaping with
the value of charge, which needs the DP value tables of dtlab's ``algos`` (not used here).

Observation: the 13-dim ``features`` vector ([SOC/100, class presence and fractions in the primary
disk and in the lookahead view]) plus, with ``--features rich`` (the config's), 5 look-ahead columns
(how many steps to the next sample of each class, shares of the good ones; docs/deep.md); the
``action_mask`` ([True, SOC >= 5]) masks the *sample* action. Rewards are scaled by the config's
``reward_scale`` (0.01). Training: random windows of ``--horizon`` steps of the training days from
random start SOCs. Evaluation: the greedy (mode) policy plays every evaluation day whole from SOC 100, all days at
once through dtlab's batched world (the env's eval mode without torchrl's per-step machinery); its total reward per day is divided by that day's DP optimum (Algorithm 1 of the
paper, computed here from the env's per-step reward table). The last line printed is
``percent_of_dp_optimum: XX.XX`` (mean over the evaluation days).
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import torch  # noqa: E402
from tensordict.nn import TensorDictModule  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402
from torchrl.envs import TransformedEnv  # noqa: E402
from torchrl.modules import MaskedCategorical, ProbabilisticActor, ValueOperator  # noqa: E402
from torchrl.objectives import ClipPPOLoss  # noqa: E402
from torchrl.objectives.value import GAE  # noqa: E402

from common import Curve, evaluate, example_parser, masked_argmax, mean_percent, report, shipped_config  # noqa: E402  (examples/common.py)
from dtlab.envs import make_env  # noqa: E402
from dtlab.envs.transforms import RichFeatures  # noqa: E402


def mlp(n_in: int, n_out: int, hidden) -> nn.Module:
    layers, d = [], n_in
    for h in hidden:
        layers += [nn.Linear(d, h), nn.Tanh()]
        d = h
    return nn.Sequential(*layers, nn.Linear(d, n_out))


def main() -> None:
    P, TR = shipped_config("ppo_features")
    ap = example_parser(__doc__, TR["max_frames"], TR["eval_every_frames"])
    ap.add_argument("--num-envs", type=int, default=P["num_envs"])
    ap.add_argument("--steps", type=int, default=P["steps_per_batch"], help="env steps per collected batch")
    ap.add_argument("--horizon", type=int, default=P["horizon"], help="training window in steps")
    ap.add_argument("--lr", type=float, default=P["lr"])
    ap.add_argument("--gamma", type=float, default=P["gamma"])
    ap.add_argument("--epochs", type=int, default=P["epochs"], help="passes over each collected batch")
    ap.add_argument("--minibatch", type=int, default=P["minibatch_size"])
    ap.add_argument("--hidden", type=lambda t: [int(x) for x in t.split(",")], default=P["hidden"],
                    help="hidden widths, comma-separated")
    ap.add_argument("--threads", type=int, default=P["threads"], help="torch CPU threads")
    ap.add_argument("--features", choices=("rich", "default"), default=P["features"],
                    help="rich: dtlab's RichFeatures transform appends 5 look-ahead columns to the 13 features")
    args = ap.parse_args()

    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    base = make_env(args.scenario, batch_size=args.num_envs, mode="train", split="train", quick=args.quick,
                    horizon=min(args.horizon, 12_000 if args.quick else 86_400), start_soc="random",
                    observations=("features", "action_mask", "day", "t"), seed=args.seed, check_actions=False)
    env = TransformedEnv(base, RichFeatures(base.pool)) if args.features == "rich" else base
    n_obs = env.observation_spec["features"].shape[-1]

    policy_net = mlp(n_obs, 2, args.hidden)
    actor = ProbabilisticActor(
        TensorDictModule(policy_net, in_keys=["features"], out_keys=["logits"]),
        in_keys={"logits": "logits", "mask": "action_mask"}, out_keys=["action"],
        distribution_class=MaskedCategorical, return_log_prob=True)
    critic = ValueOperator(mlp(n_obs, 1, args.hidden), in_keys=["features"])
    advantage = GAE(gamma=args.gamma, lmbda=P["lmbda"], value_network=critic)
    loss_fn = ClipPPOLoss(actor, critic, clip_epsilon=P["clip_epsilon"], entropy_coeff=P["entropy_coeff"],
                          critic_coeff=P["critic_coeff"], loss_critic_type="smooth_l1",
                          normalize_advantage=P["normalize_advantage"])
    opt = torch.optim.Adam(loss_fn.parameters(), lr=args.lr)

    fpb = args.num_envs * args.steps
    collector = Collector(env, actor, frames_per_batch=fpb, total_frames=max(args.frames, fpb),
                          auto_register_policy_transforms=False)
    rich = args.features == "rich"

    def greedy(td):  # the mode of the actor's MaskedCategorical
        return masked_argmax(policy_net(td["features"]), td["action_mask"])

    curve = Curve(args.curve, args.curve_every if args.curve else None,
                  lambda: mean_percent(evaluate(greedy, args.scenario, args.quick, "val", args.seed, rich=rich)))
    t0, frames = time.perf_counter(), 0
    for i, batch in enumerate(collector):
        batch = batch.exclude("collector")
        batch["next", "reward"] = batch["next", "reward"] * P["reward_scale"]  # rewards 1/10/100 -> 0.01/0.1/1
        with torch.no_grad():
            advantage(batch)
        flat = batch.reshape(-1)
        for _ in range(args.epochs):
            for idx in torch.randperm(flat.numel()).split(args.minibatch):
                ltd = loss_fn(flat[idx])
                loss = ltd["loss_objective"] + ltd["loss_critic"] + ltd["loss_entropy"]
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(loss_fn.parameters(), P["max_grad_norm"])
                opt.step()
        frames += batch.numel()
        curve.update(frames, time.perf_counter() - t0)
        if i % 20 == 0:
            print(f"frames {frames:>9d}  reward/step {float(batch['next', 'reward'].mean()) / P['reward_scale']:6.2f}  "
                  f"sample share {float(batch['action'].float().mean()):.3f}  {time.perf_counter() - t0:6.1f}s", flush=True)
    collector.shutdown()
    train_s = time.perf_counter() - t0 - curve.eval_seconds

    results = evaluate(greedy, args.scenario, args.quick, args.eval_split, args.seed, rich=rich)
    report(results, frames, train_s, args.eval_split)


if __name__ == "__main__":
    main()
