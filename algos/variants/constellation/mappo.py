"""IPPO and MAPPO on the constellation's multi-agent torchrl env (docs/constellation.md).

Both methods train one policy shared by the satellites (torchrl's ``MultiAgentMLP`` with
``share_params``) on each agent's ``("agents", "observation")``, a ``MaskedCategorical`` over
off / sample with the agent's ``action_mask``, and ``ClipPPOLoss`` with the ``("agents", ...)``
keys, GAE on the per-agent team reward and done flags. The critic decides the method: IPPO's
reads each agent's own observation; MAPPO's is *centralised* (it reads every agent's observation,
``MultiAgentMLP(centralised=True)``), which is where coordination can be learned: the team
reward of a shared target depends on who takes it. Trained by the one trainer loop; the data
source is a ``torchrl.collectors.Collector`` over the training days.
"""

from __future__ import annotations

import copy
import time
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from dtlab.algos.base import Learner, Planner, TrainContext
from dtlab.algos.model_file import read_model, write_model
from dtlab.algos.registry import register_learned, register_learner
from dtlab.algos.schema import Field
from dtlab.algos.deep_base import CollectorSource, _env_days, _scenario_of
from dtlab.envs.features import N_RICH, stacked_rich

METHODS = ("ippo", "mappo")
#: every method whose model is this shared actor (BC of the oracle's joint plan too: bc_joint.py)
ACTOR_METHODS = (*METHODS, "bc_joint")
GROUP = "agents"

PARAMS: dict[str, Field] = {
    "hidden": Field(int, 64, min=1, doc="width of the hidden layers of actor and critic"),
    "depth": Field(int, 2, min=1, doc="hidden layers of actor and critic"),
    "num_envs": Field(int, 32, min=1, doc="env rows B stepped together (each with N satellites)"),
    "steps_per_batch": Field(int, 64, min=1, doc="env steps per collected batch"),
    "horizon": Field(int, 2000, nullable=True, min=1, doc="window length of a training episode (null: whole days)"),
    "start_soc": Field(str, "random", choices=("random", "full"), doc="start SOC of a training episode"),
    "gamma": Field(float, 0.995, min=0.0, max=1.0),
    "lmbda": Field(float, 0.95, min=0.0, max=1.0),
    "lr": Field(float, 1e-3, min=0.0),
    "reward_scale": Field(float, 0.01, min=0.0, doc="rewards are multiplied by this before the loss"),
    "clip_epsilon": Field(float, 0.2, min=0.0),
    "entropy_coeff": Field(float, 0.003, min=0.0),
    "critic_coeff": Field(float, 0.5, min=0.0),
    "epochs": Field(int, 4, min=1),
    "minibatch_size": Field(int, 1024, min=1),
    "init_sample_prob": Field(float, 0.1, nullable=True, min=1e-4, max=1 - 1e-4,
                              doc="initial P(sample) everywhere (small last layer); null: default init"),
    "max_grad_norm": Field(float, 10.0, min=0.0),
    "normalize_advantage": Field(bool, False, doc="normalise advantages per minibatch"),
    "shaping": Field(str, "none", choices=("none", "value_of_charge"),
                     doc="potential-based shaping of each agent's reward with its own value of charge g(SOC_i) of the "
                         "single-satellite training days' DP (r + gamma g(SOC_i') - g(SOC_i); 0 after the day's end): "
                         "a sample's cost in charge is seen at once"),
    "bc_pretrain": Field(int, 0, min=0, doc="Adam minibatches of behavioural cloning of the oracle's joint plan "
                                            "(bc_joint.py) given to the actor before PPO; 0: none"),
    "bc_fraction": Field(float, 0.2, above=0.0, max=1.0, doc="bc_pretrain: share of the sample-labelled states kept"),
    "critic_warmup": Field(int, 0, min=0, doc="collected batches at the start in which only the critic learns (a "
                                              "cloned actor waits for a critic that values its plan)"),
    "features": Field(str, "default", choices=("default", "rich"),
                      doc="input of actor and critic: 'default', the 16-float observation, or 'rich', with the 5 rich "
                          "look-ahead columns of each satellite's own track after it (RichColumns)"),
    "threads": Field(int, 1, nullable=True, min=1),
}


def _last_layer(net: nn.Module) -> tuple[torch.Tensor, torch.Tensor]:
    """The weight and bias a shared-parameter ``MultiAgentMLP`` runs in its last layer."""
    sd = dict(net.named_parameters())
    last = max(int(k.split(".")[1]) for k in sd if k.startswith("params.") and k.endswith(".weight"))
    return sd[f"params.{last}.weight"], sd[f"params.{last}.bias"]


def _policy_net(n_obs: int, n_agents: int, hidden: int, depth: int) -> nn.Module:
    from torchrl.modules import MultiAgentMLP

    return MultiAgentMLP(n_agent_inputs=n_obs, n_agent_outputs=2, n_agents=n_agents, centralised=False, share_params=True,
                         depth=depth, num_cells=hidden, activation_class=nn.Tanh)


def actor_arch(ctx: TrainContext, p: dict, centralised_critic: bool = False) -> dict:
    """What a shared-actor model file records of its network and formation (``MAPPOPlanner``'s ``arch``):
    sizes, the input (``features``: ``default``, the world's 16-float ``observation``, or ``rich``,
    with the 5 rich look-ahead columns of the satellite's own track after it: :class:`RichColumns`),
    and the training scenes' width when they share one (the observation's offset column divides
    by its half; an export checks it)."""
    from dtlab.envs.variants.constellation import N_OBS

    arch = {"n_obs": N_OBS, "n_agents": ctx.variant.n_satellites, "hidden": p["hidden"], "depth": p["depth"],
            "centralised_critic": centralised_critic}
    if p.get("features", "default") == "rich":  # (a model file without the key reads the observation alone)
        arch.update(n_obs=N_OBS + N_RICH, features="rich")
    widths = {getattr(getattr(d, "scene", d), "W", None) for d in ctx.train_days}
    if len(widths) == 1 and isinstance(next(iter(widths)), int):
        arch["scene_width"] = next(iter(widths))
    return arch


class RichColumns:
    """The 5 rich look-ahead columns (:func:`dtlab.envs.features.rich_features`: where the next
    target of each class lies within the 73 steps the view holds whole) of each satellite's own
    track, gathered by ``(day, satellite, local_t)``; outside a satellite's pass, "none within H"."""

    def __init__(self, days):
        from dtlab.algos.variants.constellation.planners import satellite_day

        N = days[0].variant.n_satellites
        self.T = max(d.T for d in days)  # row T (and every row past a day's end): off the pass
        self.lengths = np.array([d.T for d in days], dtype=np.int64)
        self.table = np.stack([stacked_rich([satellite_day(d, i).tables for i in range(N)], self.T + 1) for d in days])

    def append(self, observation: np.ndarray, day: np.ndarray, local_t: np.ndarray) -> np.ndarray:
        """``[B, N, n_obs + 5]``: ``observation`` ``[B, N, n_obs]`` with each satellite's rich columns
        at its own row ``local_t`` ``[B, N]`` of day ``day`` ``[B]``."""
        B, N = local_t.shape
        t = np.where((local_t >= 0) & (local_t < self.lengths[day][:, None]), local_t, self.T)
        r = self.table[day[:, None], np.arange(N)[None, :], t]
        return np.concatenate([observation, r], axis=-1)


class RichInput(nn.Module):
    """:meth:`RichColumns.append` in torch, for the training batches: ``(observation [..., N, n_obs],
    day [...] or [..., 1], local_t [..., N]) -> [..., N, n_obs + 5]`` (the table is a plain
    attribute, not a buffer: it is the training days', not part of the model)."""

    def __init__(self, rich: RichColumns):
        super().__init__()
        self.table = torch.from_numpy(rich.table)  # (D, N, T + 1, 5)
        self.lengths = torch.from_numpy(rich.lengths)
        self.T = rich.T

    def forward(self, observation: torch.Tensor, day: torch.Tensor, local_t: torch.Tensor) -> torch.Tensor:
        day = day.reshape(local_t.shape[:-1]).long()
        n = local_t.shape[-1]
        lt = local_t.long()
        t = torch.where((lt >= 0) & (lt < self.lengths[day].unsqueeze(-1)), lt, torch.full_like(lt, self.T))
        r = self.table[day.unsqueeze(-1).expand_as(lt), torch.arange(n).expand_as(lt), t]
        return torch.cat([observation, r.to(observation.dtype)], dim=-1)


class MAPPOPlanner(Planner):
    """The greedy masked policy of a shared multi-agent actor (acts on ``[B, N]`` observations;
    ``features: rich``: with each satellite's :class:`RichColumns` after them)."""

    variant = "constellation"
    plays_extensions = True  # it reads only the world's observations
    observations = ("observation", "action_mask")
    needs_scene = True

    def __init__(self, arch: dict, state_dict: dict, name: str, meta: dict | None = None):
        self.arch, self.name, self.meta = dict(arch), name, dict(meta or {})
        self.rich = self.arch.get("features", "default") == "rich"
        if self.rich:
            self.observations = ("observation", "action_mask", "local_t")
        self._rich: RichColumns | None = None
        self.net = _policy_net(arch["n_obs"], arch["n_agents"], arch["hidden"], arch["depth"])
        self.net.load_state_dict(state_dict)
        self.net.eval()
        # the same MLP as numpy arrays: a rollout acts on a few rows per step, where torch's
        # per-call overhead (~100 us) would dominate the evaluation of a day
        # (MultiAgentMLP with shared parameters keeps them as ``params.<layer>.weight|bias``)
        sd = {k: v.detach().cpu().numpy() for k, v in self.net.state_dict().items()}
        idx = sorted({int(k.split(".")[1]) for k in sd if k.startswith("params.")})
        if not idx or any(f"params.{i}.weight" not in sd or sd[f"params.{i}.weight"].ndim != 2 for i in idx):
            raise ValueError(f"{name}: unexpected actor parameters {sorted(sd)} (expected one shared MLP)")
        self._layers = [(np.ascontiguousarray(sd[f"params.{i}.weight"].T, dtype=np.float32),
                         sd[f"params.{i}.bias"].astype(np.float32)) for i in idx]

    def required_observations(self) -> tuple[str, ...]:
        return ("day", "t", *self.observations)

    def bind(self, days) -> None:
        n = days[0].variant.n_satellites
        if n != self.arch["n_agents"]:
            raise ValueError(f"this {self.name} model flies {self.arch['n_agents']} satellites, the formation has {n}")
        self._rich = RichColumns(days) if self.rich else None

    def logits(self, observation: np.ndarray) -> np.ndarray:
        """``[..., 2]`` logits of the shared actor (``nn.Tanh`` MLP) for ``[..., n_obs]`` observations."""
        h = np.asarray(observation, dtype=np.float32)
        for k, (w, b) in enumerate(self._layers):
            h = h @ w + b
            if k < len(self._layers) - 1:
                np.tanh(h, out=h)
        return h

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        o = obs["observation"]
        if self._rich is not None:
            o = self._rich.append(o, obs["day"], obs["local_t"])
        z = self.logits(o)
        mask = np.asarray(obs["action_mask"], dtype=np.bool_)
        z = np.where(mask, z, -np.inf)
        return (z[..., 1] > z[..., 0]).astype(np.int64)

    def save(self, path: str | Path) -> None:
        write_model({"method": self.name, "variant": "constellation", "arch": self.arch, "state_dict": self.net.state_dict(),
                     "meta": self.meta}, path)

    @classmethod
    def load(cls, path, expect: str) -> "MAPPOPlanner":
        p = read_model(path, ACTOR_METHODS, "IPPO/MAPPO/BC", lambda b: cls(b["arch"], b["state_dict"], b["method"], b.get("meta")))
        if p.name != expect:
            raise ValueError(f"{path}: model file is for method {p.name!r}, not {expect!r}")
        return p


class MAPPOLearner(CollectorSource, Learner):
    """IPPO / MAPPO under the trainer loop (module docstring)."""

    model_suffix = ".pt"

    def __init__(self, name: str, params: dict, ctx: TrainContext):
        self.name, self.p, self.ctx, self.battery = name, dict(params), ctx, ctx.battery
        self.c = ctx.variant
        if not ctx.train_days:
            raise ValueError(f"{name}: no training days")
        self.arch = actor_arch(ctx, self.p, centralised_critic=name == "mappo")
        self.pos, self.frames_seen = 0, 0
        self.g = self._potential()
        self._build()
        self.bc_stats = {}
        if self.p["bc_pretrain"]:
            from dtlab.algos.variants.constellation.bc_joint import pretrain_actor

            self.bc_stats = pretrain_actor(self.actor_net, ctx, self.c.n_satellites, self.p["bc_pretrain"],
                                           self.p["bc_fraction"], lr=2e-3, rich=self.p["features"] == "rich")

    def _potential(self) -> torch.Tensor | None:
        """``(n_soc,)`` value of charge g(SOC) of one satellite's training days (``shaping``)."""
        if self.p["shaping"] == "none":
            return None
        from dtlab.algos.schema import ConfigError
        from dtlab.algos.variants import problem_of
        from dtlab.envs import variants

        single = variants.of(self.c).satellite_options(self.c, 0)
        got = problem_of(single).charge_potential(self.ctx.train_days, self.battery, single)
        if got is None or got[1]:  # the agents' observation carries the SOC, nothing else a potential reads
            raise ConfigError(f"{self.name}.params.shaping: value_of_charge needs a potential of the SOC alone, which "
                              f"the {variants.of(single).name} satellites' problem does not give")
        return torch.as_tensor(got[0], dtype=torch.float32)

    def _shape_rewards(self, batch) -> None:
        """Potential-based shaping of each agent's reward with its own charge (``params.shaping``),
        in reward units: ``r_i + gamma g(SOC_i') - g(SOC_i)``, ``g = 0`` after a terminal step."""
        cap = self.battery.capacity

        def soc(td):  # the observation's first column is SOC / capacity
            return torch.round(td[GROUP, "observation"][..., 0] * cap).long().clamp(0, cap)

        nxt = batch["next"]
        g_next = torch.where(nxt[GROUP, "terminated"][..., 0], torch.zeros(()), self.g[soc(nxt)])
        nxt[GROUP, "reward"] = nxt[GROUP, "reward"] + (self.p["gamma"] * g_next - self.g[soc(batch)]).unsqueeze(-1)

    def _build(self) -> None:
        from tensordict.nn import TensorDictModule
        from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
        from torchrl.objectives import ClipPPOLoss, ValueEstimators

        p, a = self.p, self.arch
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.ctx.seed)
            self.actor_net = _policy_net(a["n_obs"], a["n_agents"], a["hidden"], a["depth"])
            self.critic_net = MultiAgentMLP(n_agent_inputs=a["n_obs"], n_agent_outputs=1, n_agents=a["n_agents"],
                                            centralised=a["centralised_critic"], share_params=True, depth=a["depth"],
                                            num_cells=a["hidden"], activation_class=nn.Tanh)
        if p["init_sample_prob"] is not None:
            # MultiAgentMLP keeps the weights it runs in ``params`` (its nn.Linear modules are templates)
            w, b = _last_layer(self.actor_net)
            with torch.no_grad():
                w.mul_(0.01)
                b.copy_(torch.tensor([0.0, float(np.log(p["init_sample_prob"] / (1 - p["init_sample_prob"])))]))
        inp = (GROUP, "observation")
        actor_module = TensorDictModule(self.actor_net, in_keys=[inp], out_keys=[(GROUP, "logits")])
        critic_module = TensorDictModule(self.critic_net, in_keys=[inp], out_keys=[(GROUP, "state_value")])
        if a.get("features") == "rich":  # both read the observation with the rich columns after it
            from tensordict.nn import TensorDictSequential

            inp = (GROUP, "observation_rich")
            rich = TensorDictModule(RichInput(self._rich_columns()), in_keys=[(GROUP, "observation"), "day", (GROUP, "local_t")],
                                    out_keys=[inp])
            actor_module = TensorDictSequential(rich, TensorDictModule(self.actor_net, in_keys=[inp], out_keys=[(GROUP, "logits")]))
            critic_module = TensorDictSequential(rich, TensorDictModule(self.critic_net, in_keys=[inp],
                                                                        out_keys=[(GROUP, "state_value")]))
        self.actor = ProbabilisticActor(
            actor_module,
            in_keys={"logits": (GROUP, "logits"), "mask": (GROUP, "action_mask")}, out_keys=[(GROUP, "action")],
            distribution_class=MaskedCategorical, return_log_prob=True, log_prob_key=(GROUP, "sample_log_prob"))
        self.critic = critic_module
        self.loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=p["clip_epsilon"], entropy_bonus=True,
                                entropy_coeff=p["entropy_coeff"], critic_coeff=p["critic_coeff"],
                                loss_critic_type="smooth_l1", normalize_advantage=p["normalize_advantage"])
        self.loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"), sample_log_prob=(GROUP, "sample_log_prob"),
                           value=(GROUP, "state_value"), done=(GROUP, "done"), terminated=(GROUP, "terminated"))
        self.loss.make_value_estimator(ValueEstimators.GAE, gamma=p["gamma"], lmbda=p["lmbda"])
        self.opt = torch.optim.Adam(self.loss.parameters(), lr=p["lr"])

    def _rich_columns(self) -> RichColumns:
        """The rich columns of the training days, indexed as the training env numbers its days."""
        from dtlab.algos.evaluate import day_input

        return RichColumns([day_input(d, self.battery, i, with_scene=True, variant=self.c)
                            for i, d in enumerate(self.ctx.train_days)])

    def _train_env(self, seed: int):
        from dtlab.algos.evaluate import day_input
        from dtlab.envs import make_env

        c = self.c
        shortest = min(day_input(d, self.battery, i).T for i, d in enumerate(self.ctx.train_days)) + c.max_lag
        h = None if self.p["horizon"] is None else min(int(self.p["horizon"]), shortest)
        return make_env(_scenario_of(self.ctx.train_days), batch_size=self.p["num_envs"],
                        days=_env_days(self.ctx.train_days, True), mode="train", horizon=h,
                        start_soc="random" if self.p["start_soc"] == "random" else None,
                        observations=("observation", "action_mask", "day", "t",
                                      *(("local_t",) if self.arch.get("features") == "rich" else ())),
                        battery=self.battery, seed=seed,
                        check_actions=False, variant=c)

    def _collector_policy(self):
        return self.actor

    def frames(self, batch) -> int:
        return int(batch.numel()) * self.c.n_satellites  # agent-steps

    def update(self, batch) -> dict:
        t0 = time.perf_counter()
        p = self.p
        batch = batch.exclude("collector")
        team = float(batch["next", GROUP, "reward"][..., 0, 0].mean())  # (team reward per row and step)
        if self.g is not None:
            self._shape_rewards(batch)
        batch["next", GROUP, "reward"] = batch["next", GROUP, "reward"] * p["reward_scale"]
        with torch.no_grad():
            self.loss.value_estimator(batch, params=self.loss.critic_network_params,
                                      target_params=self.loss.target_critic_network_params)
        flat = batch.reshape(-1)
        n = flat.numel()
        self.frames_seen += n * self.c.n_satellites
        mb = min(p["minibatch_size"], n)
        losses = []
        for _ in range(p["epochs"]):
            perm = torch.randperm(n)
            for i in range(0, n - mb + 1, mb):
                with warnings.catch_warnings():  # one shared actor: advantages are normalised over rows and agents
                    warnings.filterwarnings("ignore", "You requested advantage normalization", UserWarning)
                    ltd = self.loss(flat[perm[i : i + mb]])
                if self.pos < p["critic_warmup"]:  # the actor is kept as it is
                    loss = ltd["loss_critic"]
                else:
                    loss = ltd["loss_objective"] + ltd["loss_critic"] + ltd["loss_entropy"]
                self.opt.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.loss.parameters(), p["max_grad_norm"])
                self.opt.step()
                losses.append(float(loss.detach()))
        self.pos += 1
        a = batch[GROUP, "action"]
        return {"team_reward_per_step": team, "sample_share": float(a.float().mean()), "loss": float(np.mean(losses)),
                "update_s": time.perf_counter() - t0}

    def planner(self) -> MAPPOPlanner:
        return MAPPOPlanner(self.arch, copy.deepcopy(self.actor_net.state_dict()), self.name,
                            meta={**self.p, "seed": int(self.ctx.seed), "batches": self.pos, "frames": self.frames_seen})

    def state_dict(self) -> dict:
        return {"loss": copy.deepcopy(self.loss.state_dict()), "opt": copy.deepcopy(self.opt.state_dict()), "pos": self.pos,
                "frames": self.frames_seen, "source": self.source_state()}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.opt.load_state_dict(state["opt"])
        self.pos, self.frames_seen = int(state["pos"]), int(state["frames"])
        self.load_source_state(state.get("source"))

    def summary(self) -> dict:
        return {"agent_frames": self.frames_seen, "batches": self.pos, "centralised_critic": self.arch["centralised_critic"],
                **{f"bc_{k}" if not k.startswith("bc_") else k: v for k, v in self.bc_stats.items()}}


for _m in METHODS:
    register_learner(_m, params=PARAMS, variant="constellation", multi_agent=True, cost=8, curves=True,
                     display=_m.upper())(lambda params, ctx, _m=_m: MAPPOLearner(_m, params, ctx))
    register_learned(_m, variant="constellation")(lambda path, _m=_m: MAPPOPlanner.load(path, _m))
