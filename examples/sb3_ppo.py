"""Train Stable-Baselines3 PPO on dtlab's Gymnasium env, written as SB3's own docs write it.

``make_vec_env`` on the registered id ``dtlab/DynamicTargeting-v0`` (``import dtlab`` registers
it), the default ``MlpPolicy``, then an evaluation of the deterministic policy on whole days
against the DP optimum. Nothing from dtlab's ``algos`` is used for training.

    python examples/sb3_ppo.py --quick                 # the default budget on the quick days
    python examples/sb3_ppo.py --frames 20000 --quick  # smoke run

Hyperparameters: SB3's PPO with those of dtlab's shipped ``configs/methods/ppo_features.yaml``
(gamma, GAE lambda, learning rate, epochs, minibatch, clip, entropy and value coefficients, gradient
clip, hidden widths, training windows, reward scale; flags override some), on the 13 ``features``
observation (without the config's rich look-ahead columns and its value-of-charge shaping, which
are dtlab's own): rewards scaled by 0.01 (1 / 10 / 100 become 0.01 / 0.1 / 1); training windows
of 2,000 steps from random start SOCs. The last line printed is
``percent_of_dp_optimum: XX.XX`` (mean over the evaluation days).
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402

import dtlab  # noqa: E402  (registers dtlab/DynamicTargeting-v0)
from dtlab.algos.dp import dp_optimum  # noqa: E402  (the oracle: what 100 % means)
from common import Curve, example_parser, mean_percent, report, shipped_config  # noqa: E402  (examples/common.py)


class Progress(BaseCallback):
    """Print frames, reward per step and the sample share every ``every`` frames; feed the curve."""

    def __init__(self, every: int, curve: Curve):
        super().__init__()
        self.every, self.next, self.t0, self.curve = every, every, time.perf_counter(), curve
        self.rewards, self.actions = [], []

    def _on_step(self) -> bool:
        self.curve.update(self.num_timesteps, time.perf_counter() - self.t0)
        self.rewards.append(float(np.mean(self.locals["rewards"])))
        self.actions.append(float(np.mean(self.locals["actions"])))
        if self.num_timesteps >= self.next:
            self.next += self.every
            print(f"frames {self.num_timesteps:>8d}  reward/step {100 * np.mean(self.rewards):6.2f}  "
                  f"sample share {np.mean(self.actions):.3f}  {time.perf_counter() - self.t0:6.1f}s", flush=True)
            self.rewards, self.actions = [], []
        return True


def evaluate(model, scenario: str, quick: bool, split: str) -> list[tuple[str, float, float]]:
    """``(day, total reward, DP optimum)`` of the deterministic policy on every day of ``split``:
    all days at once through the batched world (row ``d`` plays day ``d``), one ``model.predict``
    on the ``(days, 13)`` features per step."""
    from dtlab.envs.make import make_world

    world = make_world(scenario, mode="eval", split=split, quick=quick, observations=("features", "day", "t"))
    obs = world.reset()
    totals = np.zeros(world.B)
    for _ in range(world.max_steps):
        action, _ = model.predict(obs["features"], deterministic=True)
        obs = world.step(np.asarray(action, dtype=np.int64))
        totals += obs["reward"][:, 0]  # 0 once a row's day has ended
    pool, start = world.pool, world.battery.start_soc
    return [(pool.names[d], float(totals[d]), float(dp_optimum(pool.tables[d].best_reward("disk"))[start]))
            for d in range(pool.n_days)]


def main() -> None:
    P, _ = shipped_config("ppo_features")  # dtlab's PPO hyperparameters, for SB3's PPO (flags override them)
    ap = example_parser(__doc__, 1_000_000, 100_000)
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--n-steps", type=int, default=512, help="SB3's rollout length per env")
    ap.add_argument("--lr", type=float, default=P["lr"])
    ap.add_argument("--gamma", type=float, default=P["gamma"])
    args = ap.parse_args()
    torch.set_num_threads(P["threads"])

    venv = make_vec_env(dtlab.GYM_ID, n_envs=args.n_envs, seed=args.seed,
                        env_kwargs={"scenario": args.scenario, "quick": args.quick, "horizon": P["horizon"],
                                    "start_soc": P["start_soc"], "reward_scale": P["reward_scale"]})
    model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=min(P["minibatch_size"], args.n_steps * args.n_envs),
                n_epochs=P["epochs"], gamma=args.gamma, gae_lambda=P["lmbda"], learning_rate=args.lr,
                ent_coef=P["entropy_coeff"], clip_range=P["clip_epsilon"], vf_coef=P["critic_coeff"],
                max_grad_norm=P["max_grad_norm"], policy_kwargs={"net_arch": list(P["hidden"])}, seed=args.seed,
                device="cpu", verbose=0)
    curve = Curve(args.curve, args.curve_every if args.curve else None,
                  lambda: mean_percent(evaluate(model, args.scenario, args.quick, "val")))
    t0 = time.perf_counter()
    model.learn(args.frames, callback=Progress(max(args.frames // 10, 1), curve))
    train_s = time.perf_counter() - t0 - curve.eval_seconds
    results = evaluate(model, args.scenario, args.quick, args.eval_split)
    report(results, args.frames, train_s, args.eval_split)


if __name__ == "__main__":
    main()
