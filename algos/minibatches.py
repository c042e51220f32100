"""The data source of the cloning learners (``bc``, slew ``bc``, ``bc_image``): seeded minibatches
over a demonstration set, and their resumable state, under the trainer loop (docs/learners.md)."""

from __future__ import annotations

import copy
import math

import torch

from dtlab.algos.schema import Field

#: the ``lr_schedule`` param of the cloning learners (:meth:`DemonstrationMinibatches.lr_at`)
LR_SCHEDULE = Field(str, "constant", choices=("constant", "cosine"),
                    doc="learning rate over the planned minibatches: constant, or cosine decay to 0")


class DemonstrationMinibatches:
    """What the cloning learners (``bc``, slew ``bc``, ``bc_image``) share under the trainer loop:
    seeded, reshuffled-every-epoch minibatches over the demonstrations as the data source, and the
    resumable state (network, optimiser, position). Needs ``self.p`` (``batch_size``,
    ``epochs``, optionally ``lr_schedule``), ``self.ctx``, ``self.net`` and ``self.opt``; call
    :meth:`_plan_minibatches` once the demonstration count is known.

    ``lr_schedule``: ``constant`` (Adam at ``lr`` throughout) or ``cosine`` (``lr`` decayed to 0 along a
    half cosine over the planned ``epochs × minibatches per epoch``). The rate is a function of the
    minibatch position alone, so a resumed run sets the same rate as an uninterrupted one."""

    def _plan_minibatches(self, n_demos: int) -> None:
        self._n_demos = int(n_demos)
        self.per_epoch = (self._n_demos + self.p["batch_size"] - 1) // self.p["batch_size"]
        self.total_batches = self.per_epoch * self.p["epochs"]
        self.pos = 0

    def batches(self):
        bs, M = self.p["batch_size"], self._n_demos
        k = self.pos
        while k < self.total_batches:
            epoch, j = divmod(k, self.per_epoch)
            g = torch.Generator().manual_seed(int(self.ctx.seed) * 1_000_003 + epoch)
            perm = torch.randperm(M, generator=g)
            for jj in range(j, self.per_epoch):
                self._set_lr(k)
                yield {"unit": k, "epoch": epoch, "idx": perm[jj * bs : (jj + 1) * bs]}
                k += 1

    def lr_at(self, k: int) -> float:
        """The learning rate of minibatch ``k`` (0-based) under ``lr_schedule``."""
        lr = float(self.p["lr"])
        if self.p.get("lr_schedule", "constant") == "cosine":
            return lr * 0.5 * (1.0 + math.cos(math.pi * min(k, self.total_batches) / max(1, self.total_batches)))
        return lr

    def _set_lr(self, k: int) -> None:
        if self.p.get("lr_schedule", "constant") != "constant":
            lr = self.lr_at(k)
            for group in self.opt.param_groups:
                group["lr"] = lr

    def frames(self, batch) -> int:
        return int(batch["idx"].numel())

    def state_dict(self) -> dict:
        return {"net": copy.deepcopy(self.net.state_dict()), "opt": copy.deepcopy(self.opt.state_dict()), "pos": self.pos}

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.opt.load_state_dict(state["opt"])
        self.pos = int(state["pos"])
