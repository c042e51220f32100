"""Train DQN on the dynamic-targeting env with plain torchrl, then evaluate it against the DP optimum.

A stand-alone torchrl client in the shape of torchrl's DQN tutorial: ``Collector`` with an
ε-greedy ``QValueActor`` (``EGreedyModule``, the env's ``action_mask``), a
``TensorDictReplayBuffer``, ``DQNLoss`` (double DQN) with a ``SoftUpdate`` target and n-step
returns through torchrl's ``MultiStep`` postproc. Nothing from dtlab's ``algos`` package is used.

    python examples/train_dqn.py --quick                  # the default budget on the quick days
    python examples/train_dqn.py --frames 8192 --quick    # smoke run

Hyperparameters: those of the shipped ``configs/methods/dqn_features.yaml`` (what ``dtlab train
--config dqn_features`` trains; each has a flag to override it), except its reward shaping with
the value of charge, which needs the DP value tables of dtlab's ``algos`` (not used here).
Choices (docs/training.md explains each): the ``features`` observation with dtlab's
``RichFeatures`` transform (13 + 5 look-ahead columns: where the next good target is); rewards
scaled by 0.01; 16-step returns (one-step TD learns the battery cost of a sample too slowly);
gamma 0.995; the snapshot best on the validation days (evaluated every ``--curve-every`` frames)
is the one tested. The last line printed is ``percent_of_dp_optimum: XX.XX`` (mean over the days).
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import torch  # noqa: E402
from tensordict.nn import TensorDictModule, TensorDictSequential  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer  # noqa: E402
from torchrl.data.postprocs import MultiStep  # noqa: E402
from torchrl.envs import TransformedEnv  # noqa: E402
from torchrl.modules import EGreedyModule, QValueActor  # noqa: E402
from torchrl.objectives import DQNLoss, SoftUpdate  # noqa: E402

from common import Curve, evaluate, example_parser, masked_argmax, mean_percent, report, shipped_config  # noqa: E402  (examples/common.py)
from dtlab.envs import make_env  # noqa: E402
from dtlab.envs.transforms import RichFeatures  # noqa: E402


def main() -> None:
    P, TR = shipped_config("dqn_features")
    ap = example_parser(__doc__, TR["max_frames"], TR["eval_every_frames"],
                        "frames between two validation evaluations (the curve, and the model kept: best on validation)")
    ap.add_argument("--num-envs", type=int, default=P["num_envs"])
    ap.add_argument("--steps", type=int, default=P["steps_per_batch"], help="env steps per collected batch")
    ap.add_argument("--n-steps", type=int, default=P["n_steps"], help="n of the n-step return")
    ap.add_argument("--updates", type=int, default=P["updates_per_batch"], help="gradient steps per collected batch")
    ap.add_argument("--lr", type=float, default=P["lr"])
    ap.add_argument("--gamma", type=float, default=P["gamma"])
    ap.add_argument("--eps-frames", type=int, default=P["eps_frames"],
                    help=f"frames over which epsilon anneals {P['eps_init']} -> {P['eps_end']}")
    ap.add_argument("--hidden", type=lambda t: [int(x) for x in t.split(",")], default=P["hidden"],
                    help="hidden widths, comma-separated")
    args = ap.parse_args()

    torch.manual_seed(args.seed)
    torch.set_num_threads(P["threads"])
    base = make_env(args.scenario, batch_size=args.num_envs, mode="train", split="train", quick=args.quick,
                    horizon=P["horizon"], start_soc=P["start_soc"] if P["start_soc"] == "random" else None,
                    observations=("features", "action_mask", "day", "t"), seed=args.seed, check_actions=False)
    env = TransformedEnv(base, RichFeatures(base.pool)) if P["features"] == "rich" else base
    n_obs = env.observation_spec["features"].shape[-1]

    layers, d = [], n_obs
    for h in args.hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    net = nn.Sequential(*layers, nn.Linear(d, 2))
    qnet = QValueActor(TensorDictModule(net, in_keys=["features"], out_keys=["action_value"]), in_keys=["features"],
                       spec=env.action_spec_unbatched, action_mask_key="action_mask")
    explore = EGreedyModule(env.action_spec, eps_init=P["eps_init"], eps_end=P["eps_end"],
                            annealing_num_steps=args.eps_frames, action_mask_key="action_mask")
    policy = TensorDictSequential(qnet, explore)
    loss_fn = DQNLoss(qnet, action_space=env.action_spec_unbatched, double_dqn=True, delay_value=True,
                      loss_function=P["loss"])
    loss_fn.make_value_estimator(gamma=args.gamma)
    target = SoftUpdate(loss_fn, tau=P["tau"])
    opt = torch.optim.Adam(loss_fn.parameters(), lr=args.lr)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(P["buffer_size"]), batch_size=P["batch_size"])

    fpb = args.num_envs * args.steps
    collector = Collector(env, policy, frames_per_batch=fpb, total_frames=max(args.frames, fpb),
                          postproc=MultiStep(gamma=args.gamma, n_steps=args.n_steps), auto_register_policy_transforms=False)
    rich = P["features"] == "rich"

    def greedy(td):  # QValueActor's masked argmax of the Q-values
        return masked_argmax(net(td["features"]), td["action_mask"])

    best = {}  # DQN's greedy policy drifts after its peak: keep the snapshot that is best on validation
    curve = Curve(args.curve, args.curve_every,
                  lambda: mean_percent(evaluate(greedy, args.scenario, args.quick, "val", args.seed, rich=rich)),
                  on_best=lambda: best.update({k: v.clone() for k, v in qnet.state_dict().items()}))
    t0, frames = time.perf_counter(), 0
    for i, batch in enumerate(collector):
        batch = batch.exclude("collector")
        batch["next", "reward"] = batch["next", "reward"] * P["reward_scale"]  # rewards 1/10/100 -> 0.01/0.1/1
        buffer.extend(batch.reshape(-1))
        frames += batch.numel()
        explore.step(batch.numel())
        if frames >= P["learning_starts"]:
            for _ in range(args.updates):
                ltd = loss_fn(buffer.sample())
                opt.zero_grad()
                ltd["loss"].backward()
                nn.utils.clip_grad_norm_(loss_fn.parameters(), P.get("max_grad_norm", 10.0))  # dtlab's default
                opt.step()
                target.step()
        curve.update(frames, time.perf_counter() - t0)
        if i % 20 == 0:
            raw = batch.get(("next", "original_reward"), None)  # MultiStep keeps the one-step reward here
            raw = raw if raw is not None else batch["next", "reward"] / P["reward_scale"]
            print(f"frames {frames:>9d}  reward/step {float(raw.float().mean()):6.2f}  "
                  f"sample share {float(batch['action'].float().mean()):.3f}  eps {float(explore.eps):.3f}  "
                  f"{time.perf_counter() - t0:6.1f}s", flush=True)
    collector.shutdown()
    train_s = time.perf_counter() - t0 - curve.eval_seconds
    curve.update(frames + curve.every, time.perf_counter() - t0)  # the last model is a candidate too
    qnet.load_state_dict(best)
    print(f"selected the snapshot best on validation ({curve.best:.2f} %)")

    results = evaluate(greedy, args.scenario, args.quick, args.eval_split, args.seed, rich=rich)
    report(results, frames, train_s, args.eval_split)


if __name__ == "__main__":
    main()
