"""Behavioural cloning on the lookahead image (``bc_image``): the DP expert's labels, a CNN input.

The paper's future work asks for full images instead of engineered state vectors; reinforcement
learning on the image alone (``dqn_image``, ``ppo_image``) stays far below the feature rows
(docs/deep.md). This learner gives the CNN the supervision first: the demonstrations of
:func:`dtlab.algos.bc.demonstrations` (DP labels, soft ties, class-balanced), each step's lookahead
image pooled exactly as the env's image observation is (:func:`dtlab.algos.deep_base.day_pooled_images`),
and the same :class:`~dtlab.algos.nets.ImageNet` (``pixels: both``: class fractions and presence per
block) with two logits. Its model file is a :class:`~dtlab.algos.deep_base.DeepPlanner` (greedy: sample
iff ``logit[1] > logit[0]``), and ``ppo_image``'s ``init_model`` starts PPO from it (fine-tuning).
"""

from __future__ import annotations

import copy
import time

import numpy as np
import torch
from torch import nn

from dtlab.algos.base import Learner, TrainContext
from dtlab.algos.bc import demonstrations
from dtlab.algos.minibatches import LR_SCHEDULE, DemonstrationMinibatches
from dtlab.algos.deep_base import IMAGE_SHAPE, DeepPlanner, day_pooled_images, int_list, register_loaders
from dtlab.algos.evaluate import day_input
from dtlab.algos.nets import build_net, pooled_shape
from dtlab.algos.registry import register_learner
from dtlab.algos.schema import Field
from dtlab.algos.threads import torch_threads

BC_IMAGE_PARAMS: dict[str, Field] = {
    "fraction": Field(float, 0.01, min=0.0, max=1.0, doc="probability of keeping a (t, SOC) state"),
    "balance": Field(bool, True, doc="balance demonstrations across the three classes"),
    "ties": Field(str, "soft", choices=("off", "sample", "soft", "drop"), doc="expert label where both actions are optimal"),
    "hidden": Field(list, [32, 32], item=int, min=1, doc="hidden widths of the head"),
    "channels": Field(list, [16, 32], item=int, min=1, doc="CNN channels (3x3, stride 2)"),
    "embed": Field(int, 64, min=1, doc="CNN embedding width"),
    "encoder": Field(str, "conv", choices=("conv", "linear"), doc="'conv' or 'linear' encoder"),
    "pixels": Field(str, "both", choices=("fraction", "presence", "both"), doc="per block: fraction, presence or both"),
    "block": Field(list, [8, 8], item=int, min=1, doc="pooling block (rows, columns) in pixels"),
    "lr": Field(float, 1e-3, min=0.0, doc="Adam learning rate"),
    "lr_schedule": LR_SCHEDULE,
    "batch_size": Field(int, 1024, min=1, doc="minibatch size"),
    "epochs": Field(int, 10, min=1, doc="passes over the demonstrations"),
    "threads": Field(int, 1, nullable=True, min=1, doc="torch threads (null: torch's default)"),
}

register_loaders(("bc_image",))


class BCImageLearner(DemonstrationMinibatches, Learner):
    """Minibatches of image demonstrations under the trainer loop (one batch = one minibatch)."""

    name = "bc_image"
    model_suffix = ".pt"

    def __init__(self, params: dict, ctx: TrainContext):
        p = self.p = dict(params)
        self.ctx, self.battery = ctx, ctx.battery
        block = int_list(p, "block", "bc_image", 2)
        self.arch = {"input": "image", "hidden": int_list(p, "hidden", "bc_image"), "n_out": 2, "block": block,
                     "block_area": block[0] * block[1], "pooled": list(pooled_shape(IMAGE_SHAPE, block)),
                     "channels": int_list(p, "channels", "bc_image"), "embed": int(p["embed"]), "encoder": p["encoder"],
                     "pixels": p["pixels"], "variant": ctx.variant.variant, "variant_options": ctx.variant.as_dict(),
                     "timeline": True}
        t0 = time.perf_counter()
        self.images, self.step_of, self.soc, self.y, self.stats = self._dataset(ctx)
        self.dataset_s = time.perf_counter() - t0
        if self.y.numel() == 0:
            raise ValueError("bc_image: the demonstration set is empty")
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(ctx.seed)
            self.net = build_net(self.arch)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=p["lr"])
        self._plan_minibatches(self.y.numel())

    def _dataset(self, ctx: TrainContext):
        """Pooled images of the kept steps only (``(S, 3, gh, gw) uint8``), and per demonstration
        the index of its image, its SOC / capacity and its label."""
        p, b = self.p, ctx.battery
        rng = np.random.default_rng([ctx.seed, 0xB1C])
        imgs, steps, socs, ys = [], [], [], []
        n_img = 0
        for i, d in enumerate(ctx.train_days):
            di = day_input(d, b, i, with_scene=True, variant=ctx.variant)
            t, s, a = demonstrations(di, b, p["fraction"], p["balance"], rng, p["ties"])
            uniq, inv = np.unique(t, return_inverse=True)
            pooled = day_pooled_images(di, self.arch["block"])
            imgs.append(pooled[torch.from_numpy(uniq)])
            del pooled
            steps.append(inv + n_img)
            n_img += len(uniq)
            socs.append((s / b.capacity).astype(np.float32))
            ys.append(a.astype(np.float32))
        y = torch.from_numpy(np.concatenate(ys))
        stats = {"demonstrations": int(y.numel()), "images": n_img, "share_sample": float(y.mean()) if y.numel() else 0.0}
        return (torch.cat(imgs), torch.from_numpy(np.concatenate(steps)), torch.from_numpy(np.concatenate(socs)), y, stats)


    def update(self, batch) -> dict:
        idx = batch["idx"]
        self.net.train()
        with torch_threads(self.p["threads"]):
            out = self.net(self.soc[idx, None], self.images[self.step_of[idx]])
            logit = out[:, 1] - out[:, 0]  # two logits, as a PPO actor has them: P(sample) = sigmoid(difference)
            loss = nn.functional.binary_cross_entropy_with_logits(logit, self.y[idx])
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
        self.pos = batch["unit"] + 1
        with torch.no_grad():
            acc = ((logit > 0).float() == (self.y[idx] >= 0.5).float()).float().mean()
        return {"epoch": batch["epoch"], "loss": float(loss.detach()), "accuracy": float(acc)}

    def planner(self) -> DeepPlanner:
        meta = {**self.p, "seed": int(self.ctx.seed), "pos": self.pos, **self.stats}
        return DeepPlanner(self.arch, copy.deepcopy(self.net.state_dict()), "bc_image", self.battery.capacity,
                           self.battery.min_soc, meta)

    def summary(self) -> dict:
        return {**self.stats, "dataset_s": round(self.dataset_s, 3), "minibatches_per_epoch": self.per_epoch}


@register_learner("bc_image", params=BC_IMAGE_PARAMS, cost=6, display="BC (image)")
def _make_bc_image(params: dict, ctx: TrainContext) -> Learner:
    return BCImageLearner(params, ctx)
