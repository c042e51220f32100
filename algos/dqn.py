"""Double DQN on the batched torchrl env (the paper's future work), feature or image input.

``dqn_features`` and ``dqn_image`` (base problem; ``dqn_features`` also in the slew variant),
trained by the one trainer loop; what they share with PPO (the training env, the greedy planner,
the learner base) is in :mod:`dtlab.algos.deep_base`.

DQN (torchrl ``DQNLoss(double_dqn=True, delay_value=True)``)
------------------------------------------------------------
``n_steps``-step targets ``sum_i γ^i r_{t+i} + γ^k Q_target(s_{t+k}, argmax_a' Q(s_{t+k}, a'))``
(:func:`n_step_returns` on each collector batch, then ``make_value_estimator(TD0, gamma)``, which
reads ``steps_to_next_obs``; ``n_steps: 1`` is TD(0)),
uniform ``TensorDictReplayBuffer`` on a ``LazyTensorStorage`` of ``buffer_size`` transitions
(torchrl's prioritised sampler needs its compiled extension, which does not load with this torch
build), ``updates_per_batch`` Adam steps of
``batch_size`` transitions per collected batch (after ``learning_starts`` frames), target network
by ``SoftUpdate(tau)`` after every step or ``HardUpdate`` every ``hard_update_every`` steps.
Exploration: ``EGreedyModule`` with ε annealed linearly from ``eps_init`` to ``eps_end`` over
``eps_frames`` frames. Loss: smooth L1 (Huber) or L2.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np
import torch
from torch import nn

from dtlab.algos.collector_state import replay_snapshot, restore_replay
from dtlab.algos.deep_base import COMMON_PARAMS, DeepLearner, in_keys_of, needs_of, register_loaders
from dtlab.algos.registry import ANY, register_learner
from dtlab.algos.schema import Field

METHODS = ("dqn_features", "dqn_image")

DQN_PARAMS: dict[str, Field] = {
    **COMMON_PARAMS,
    "batch_size": Field(int, 256, min=1, doc="replay minibatch size"),
    "updates_per_batch": Field(int, 8, min=1, doc="gradient steps per collected batch"),
    "buffer_size": Field(int, 100_000, min=1, doc="replay capacity in transitions"),
    "learning_starts": Field(int, 4096, min=0, doc="frames collected before the first update"),
    "eps_init": Field(float, 1.0, min=0.0, max=1.0, doc="ε at the start"),
    "eps_end": Field(float, 0.05, min=0.0, max=1.0, doc="ε after eps_frames"),
    "eps_frames": Field(int, 100_000, min=1, doc="frames of the linear ε annealing"),
    "target_update": Field(str, "soft", choices=("soft", "hard"), doc="SoftUpdate (tau) or HardUpdate"),
    "tau": Field(float, 0.005, min=0.0, max=1.0, doc="soft update rate (1 - torchrl's eps)"),
    "hard_update_every": Field(int, 500, min=1, doc="gradient steps between hard target updates"),
    "loss": Field(str, "smooth_l1", choices=("smooth_l1", "l2"), doc="TD loss"),
    "n_steps": Field(int, 1, min=1, doc="n-step returns (1 = TD(0)); windows stop at done and at the batch end"),
}


def n_step_returns(batch, gamma: float, n: int):
    """``n``-step transitions of a collector batch ``[B, T]`` (in place of torchrl's ``MultiStep``
    postproc, which does not carry a *terminated* flag back to the earlier steps of a window).

    For each ``(b, t)``: ``k`` = the steps ``t .. t + k - 1`` up to ``n``, the first done or the
    end of the batch; ``("next", "reward")`` becomes ``sum_i gamma**i r_{t+i}``, ``("next", ...)``
    the next observation (and done / terminated flags) of step ``t + k - 1`` and
    ``steps_to_next_obs = k`` (torchrl's TD(0) estimator then discounts the bootstrap by
    ``gamma**k``). ``n = 1`` returns the batch unchanged.
    """
    if n <= 1:
        return batch
    B, T = batch.shape
    r = batch["next", "reward"].reshape(B, T)
    done = batch["next", "done"].reshape(B, T)
    ret = torch.zeros(B, T)
    last = torch.zeros(B, T, dtype=torch.int64)  # offset of the transition whose next obs we bootstrap from
    alive = torch.ones(B, T, dtype=torch.bool)
    ar = torch.arange(T)
    for k in range(n):
        idx = ar + k
        ok = alive & (idx < T)[None, :]
        idc = idx.clamp(max=T - 1)
        ret += torch.where(ok, (gamma ** k) * r[:, idc], torch.zeros(()))
        last = torch.where(ok, torch.full_like(last, k), last)
        alive = ok & ~done[:, idc]
    src = (torch.arange(B)[:, None] * T + ar[None, :] + last).reshape(-1)
    nxt = batch["next"].reshape(-1)[src].reshape(B, T)
    nxt["reward"] = ret.view(B, T, 1)
    batch["next"] = nxt
    batch["steps_to_next_obs"] = (last + 1).view(B, T, 1)
    return batch


class DQNLearner(DeepLearner):
    """Double DQN (see the module docstring)."""

    algo = "dqn"

    def _build(self) -> None:
        from torchrl.data import Categorical, LazyTensorStorage, TensorDictReplayBuffer
        from torchrl.data.replay_buffers import RandomSampler
        from torchrl.modules import EGreedyModule, QValueActor
        from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate, ValueEstimators
        from tensordict.nn import TensorDictSequential

        p = self.p
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.ctx.seed)
            net = self._net(self.n_out)
        self.qnet = net
        self.actor = QValueActor(net, in_keys=in_keys_of(self.inp), spec=Categorical(self.n_out), action_space="categorical",
                                 action_mask_key="action_mask")
        self.egreedy = EGreedyModule(Categorical(self.n_out), eps_init=p["eps_init"], eps_end=p["eps_end"],
                                     annealing_num_steps=p["eps_frames"], action_mask_key="action_mask")
        self.explore = TensorDictSequential(self.actor, self.egreedy)
        self.loss = DQNLoss(self.actor, loss_function=p["loss"], delay_value=True, double_dqn=True,
                            action_space=Categorical(self.n_out))
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=p["gamma"])
        if p["target_update"] == "soft":
            self.target = SoftUpdate(self.loss, eps=1.0 - p["tau"])
        else:
            self.target = HardUpdate(self.loss, value_network_update_interval=p["hard_update_every"])
        self.opt = torch.optim.Adam(self.loss.parameters(), lr=p["lr"])
        self.rb = TensorDictReplayBuffer(storage=LazyTensorStorage(p["buffer_size"]), sampler=RandomSampler())
        self.grad_steps = 0

    def _policy(self):
        return self.explore

    def _greedy_net(self) -> nn.Module:
        return self.qnet

    def update(self, batch) -> dict:
        t0 = time.perf_counter()
        p = self.p
        stats, batch = self._prepared(batch)
        batch = n_step_returns(batch, p["gamma"], p["n_steps"]).reshape(-1)
        self.rb.extend(batch)
        n = batch.numel()
        self.frames_seen += n
        # linear ε schedule in closed form (EGreedyModule.step(n) loops n times in Python: ~60 ms a batch)
        p_eps = min(1.0, self.frames_seen / max(1, p["eps_frames"]))
        self.egreedy.eps.data.fill_(p["eps_init"] + (p["eps_end"] - p["eps_init"]) * p_eps)
        losses, qs = [], []
        if self.frames_seen >= p["learning_starts"]:
            # one draw for the batch's updates, split into minibatches: the same indices as one draw per
            # update (the sampler's randint is serial and nothing between the updates draws), 8x faster
            bs = p["batch_size"]
            drawn = self.rb.sample(bs * p["updates_per_batch"])
            for k in range(p["updates_per_batch"]):
                sample = drawn[k * bs : (k + 1) * bs]
                loss = self.loss(sample)["loss"]
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.loss.parameters(), p["max_grad_norm"])
                self.opt.step()
                self.target.step()
                self.grad_steps += 1
                losses.append(float(loss.detach()))
            with torch.no_grad():
                qs.append(float(self.actor(sample.clone(False))["chosen_action_value"].abs().mean()))
        self.pos += 1
        out = {**stats, "epsilon": float(self.egreedy.eps), "grad_steps": self.grad_steps,
               "update_s": time.perf_counter() - t0}
        if losses:
            out["loss"] = float(np.mean(losses))
            out["q_abs_mean"] = qs[-1]
            # RMS TD error relative to the Q scale (smooth L1 = 0.5 d^2 for |d| < 1)
            out["td_rel"] = math.sqrt(2.0 * out["loss"]) / max(qs[-1], 1e-8)
        return out

    def state_dict(self) -> dict:
        return {"loss": copy.deepcopy(self.loss.state_dict()), "opt": copy.deepcopy(self.opt.state_dict()),
                "egreedy": copy.deepcopy(self.egreedy.state_dict()), "replay": replay_snapshot(self.rb),
                "pos": self.pos, "frames": self.frames_seen, "grad_steps": self.grad_steps,
                "target_counter": getattr(self.target, "counter", 0), "source": self.source_state()}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.opt.load_state_dict(state["opt"])
        self.egreedy.load_state_dict(state["egreedy"])
        if "replay" not in state:
            raise ValueError("a checkpoint from an older dtlab (its replay buffer cannot be restored); start a new run")
        restore_replay(self.rb, state["replay"])
        self.pos, self.frames_seen, self.grad_steps = int(state["pos"]), int(state["frames"]), int(state["grad_steps"])
        if hasattr(self.target, "counter"):
            self.target.counter = int(state.get("target_counter", 0))
        self.load_source_state(state.get("source"))


for _m in METHODS:
    register_learner(_m, params=DQN_PARAMS, variant=ANY, needs=needs_of(_m), cost=9 if _m.endswith("image") else 7,
                     curves=True, display=f"DQN ({_m.split('_', 1)[1]})")(
        lambda params, ctx, _m=_m: DQNLearner(_m, params, ctx))
register_loaders(METHODS)
