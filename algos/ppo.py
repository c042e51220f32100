"""PPO on the batched torchrl env (the paper's future work), feature or image input.

``ppo_features`` and ``ppo_image`` (base problem; ``ppo_features`` also in the slew variant),
trained by the one trainer loop; what they share with DQN (the training env, the greedy planner,
the learner base) is in :mod:`dtlab.algos.deep_base`.

PPO (torchrl ``ClipPPOLoss`` + ``GAE``)
---------------------------------------
Per batch: GAE(``gamma``, ``lmbda``) advantages with the critic, then ``epochs`` passes over the
batch in shuffled minibatches of ``minibatch_size``: clipped surrogate (``clip_epsilon``), critic
loss (smooth L1, ``critic_coeff``), entropy bonus (``entropy_coeff``), gradient norm clipped to
``max_grad_norm``. Actor and critic are separate networks of the same architecture.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np
import torch
from torch import nn

from dtlab.algos.deep_base import COMMON_PARAMS, DeepLearner, in_keys_of, needs_of, register_loaders
from dtlab.algos.registry import ANY, register_learner
from dtlab.algos.schema import Field

METHODS = ("ppo_features", "ppo_image")

PPO_PARAMS: dict[str, Field] = {
    **COMMON_PARAMS,
    "lmbda": Field(float, 0.95, min=0.0, max=1.0, doc="GAE λ"),
    "clip_epsilon": Field(float, 0.2, min=0.0, doc="PPO clip range"),
    "entropy_coeff": Field(float, 0.01, min=0.0, doc="entropy bonus weight"),
    "critic_coeff": Field(float, 0.5, min=0.0, doc="critic loss weight"),
    "epochs": Field(int, 4, min=1, doc="passes over each collected batch"),
    "minibatch_size": Field(int, 1024, min=1, doc="PPO minibatch size"),
    "normalize_advantage": Field(bool, True, doc="normalise advantages per minibatch"),
    "init_sample_prob": Field(float, None, nullable=True, min=1e-4, max=1 - 1e-4,
                              doc="initial policy: P(sample) everywhere (small last layer); null: default init"),
    "init_model": Field(str, None, nullable=True,
                        doc="start the actor (and the critic's encoder) from this bc_image / ppo model file "
                            "(same architecture): fine-tuning"),
}


class PPOLearner(DeepLearner):
    """PPO with the clipped objective and GAE (see the module docstring)."""

    algo = "ppo"

    def _init_from(self, path: str) -> None:
        """Load a pretrained actor (e.g. ``bc_image``'s CNN and head) and copy its image encoder
        into the critic; ``ConfigError`` when the file's architecture is not this learner's."""
        from dtlab.algos.deep_base import DeepPlanner
        from dtlab.algos.schema import ConfigError

        try:
            pre = DeepPlanner.load(path)
        except ValueError as exc:
            raise ConfigError(f"{self.name}.params.init_model: {exc}") from None
        keys = ("input", "hidden", "n_out", "block", "channels", "embed", "encoder", "pixels", "features")
        theirs, ours = ({k: a.get(k) for k in keys} for a in (pre.arch, self.arch))
        if theirs != ours:
            diff = next(k for k in keys if theirs[k] != ours[k])
            raise ConfigError(f"{self.name}.params.init_model: {path} has {diff} = {theirs[diff]!r}, this learner "
                              f"{ours[diff]!r}")
        self.actor_net.load_state_dict(pre.net.state_dict())
        if hasattr(self.critic_net, "encoder"):
            self.critic_net.encoder.load_state_dict(pre.net.encoder.state_dict())

    def _build(self) -> None:
        from tensordict.nn import TensorDictModule
        from torchrl.modules import MaskedCategorical, ProbabilisticActor, ValueOperator
        from torchrl.objectives import ClipPPOLoss
        from torchrl.objectives.value import GAE

        p = self.p
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.ctx.seed)
            self.actor_net = self._net(self.n_out)
            self.critic_net = self._net(1)
        if p["init_sample_prob"] is not None:
            # start from a policy that samples with probability init_sample_prob everywhere (small last
            # layer): a 50/50 policy keeps the battery empty, so the value of charge is never seen
            last = self.actor_net.head.rest[-1]
            with torch.no_grad():
                last.weight.mul_(0.01)
                bias = torch.zeros(self.n_out)
                bias[1::2] = math.log(p["init_sample_prob"] / (1.0 - p["init_sample_prob"]))  # odd actions sample
                last.bias.copy_(bias)
        if p["init_model"] is not None:
            self._init_from(p["init_model"])
        self.actor = ProbabilisticActor(
            TensorDictModule(self.actor_net, in_keys=in_keys_of(self.inp), out_keys=["logits"]),
            in_keys={"logits": "logits", "mask": "action_mask"}, out_keys=["action"],
            distribution_class=MaskedCategorical, return_log_prob=True)
        self.critic = ValueOperator(self.critic_net, in_keys=in_keys_of(self.inp))
        self.gae = GAE(gamma=p["gamma"], lmbda=p["lmbda"], value_network=self.critic, average_gae=False)
        self.loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=p["clip_epsilon"], entropy_bonus=True,
                                entropy_coeff=p["entropy_coeff"], critic_coeff=p["critic_coeff"],
                                loss_critic_type="smooth_l1", normalize_advantage=p["normalize_advantage"])
        self.opt = torch.optim.Adam(self.loss.parameters(), lr=p["lr"])

    def _policy(self):
        return self.actor

    def _greedy_net(self) -> nn.Module:
        return self.actor_net

    def update(self, batch) -> dict:
        t0 = time.perf_counter()
        p = self.p
        stats, batch = self._prepared(batch)
        with torch.no_grad():
            self.gae(batch)
        flat = batch.reshape(-1)
        n = flat.numel()
        self.frames_seen += n
        mb = min(p["minibatch_size"], n)
        acc = {"loss_objective": [], "loss_critic": [], "loss_entropy": [], "entropy": []}
        for _ in range(p["epochs"]):
            perm = torch.randperm(n)
            for i in range(0, n - mb + 1, mb):
                sub = flat[perm[i : i + mb]]
                ltd = self.loss(sub)
                loss = ltd["loss_objective"] + ltd["loss_critic"] + ltd["loss_entropy"]
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.loss.parameters(), p["max_grad_norm"])
                self.opt.step()
                for k in acc:
                    if k in ltd.keys():
                        acc[k].append(float(ltd[k].detach()))
        self.pos += 1
        out = {**stats, "update_s": time.perf_counter() - t0,
               "advantage_abs": float(batch["advantage"].abs().mean())}
        out.update({k: float(np.mean(v)) for k, v in acc.items() if v})
        out["loss"] = out.get("loss_objective", 0.0) + out.get("loss_critic", 0.0) + out.get("loss_entropy", 0.0)
        return out

    def state_dict(self) -> dict:
        return {"loss": copy.deepcopy(self.loss.state_dict()), "opt": copy.deepcopy(self.opt.state_dict()),
                "pos": self.pos, "frames": self.frames_seen, "source": self.source_state()}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.opt.load_state_dict(state["opt"])
        self.pos, self.frames_seen = int(state["pos"]), int(state["frames"])
        self.load_source_state(state.get("source"))


for _m in METHODS:
    register_learner(_m, params=PPO_PARAMS, variant=ANY, needs=needs_of(_m), cost=9 if _m.endswith("image") else 7,
                     curves=True, display=f"PPO ({_m.split('_', 1)[1]})")(
        lambda params, ctx, _m=_m: PPOLearner(_m, params, ctx))
register_loaders(METHODS)
