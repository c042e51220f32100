"""Ablation of the slew BC's input (docs/slew.md, "BC: what its input lacks"), on validation days only.

The slew BC of ``configs/methods/slew/bc.yaml`` reads the slew world's features: per move, the
class of the cell it leads to now and the best class that cell reaches within the lookahead, but
not *when*. This script trains the same kind of clone (the slew DP's optimal actions as soft
labels at sampled ``(t, SOC, cell)``, masked logits, soft cross-entropy) with, besides those
features and a one-hot of the cell, the classes of every pointing cell at the steps
``t .. t + H - 1`` that the lookahead holds whole (``H = 74``), max-pooled over blocks of
``--pool`` steps, one-hot of classes 1 and 2 (``--window 0``: without them). It plays the
validation days through the slew world and prints the percent of the slew DP optimum.

    python benchmarks/slew_bc_window.py --pool 4 --epochs 20           # with the window (about 15 min)
    python benchmarks/slew_bc_window.py --window 0 --epochs 40         # the features alone

It is an experiment, not a method: the window is read from the days' tables (what the slew MPC
plans over), and the clone is not a dtlab model (it is neither saved nor exported).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="cloud", choices=("cloud", "storm"))
    ap.add_argument("--quick", action="store_true", help="the quick benchmark")
    ap.add_argument("--fraction", type=float, default=0.02, help="share of each training day's steps kept")
    ap.add_argument("--states", type=int, default=64, help="random (SOC, cell) states per kept step")
    ap.add_argument("--hidden", type=int, default=256, help="width of the two hidden layers")
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seconds", type=float, default=900, help="stop training after the epoch that passes this")
    ap.add_argument("--window", type=int, default=1, choices=(0, 1), help="1: add the cells' class window")
    ap.add_argument("--pool", type=int, default=4, help="steps per block of the window (max over the block)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)

    import torch
    from torch import nn

    from dtlab.algos.base import Planner
    from dtlab.algos.evaluate import day_input, eval_world, evaluate_days, mean_percent
    from dtlab.algos.variants.slew.bc import NEG, slew_demonstrations
    from dtlab.algos.variants.slew.days import cell_classes, slew_geometry
    from dtlab.config import load_reproduce, resolve_config
    from dtlab.envs.benchmark import Benchmark

    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "2")))
    cfg = load_reproduce(resolve_config("reproduce_slew"))
    slew, bat = cfg.variant, cfg.battery
    bm = Benchmark(cfg.benchmark(a.scenario, a.quick), progress=False)
    train = [day_input(d, bat, i, variant=slew) for i, d in enumerate(bm.split("train"))]
    sg = slew_geometry(slew)
    P, H, k = sg.n_cells, 74, max(1, a.pool)
    n_blocks = -(-H // k)
    eye = np.eye(P, dtype=np.float32)

    def window(cc: np.ndarray, rows: np.ndarray, ts: np.ndarray) -> np.ndarray:
        """``(n, 2 * n_blocks * P) float32``: classes 1 and 2 of every cell over the blocks of
        steps ``t .. t + H - 1`` of day row ``rows`` (``cc``: ``(D, T + H, P)``, -1 past the end)."""
        w = cc[rows[:, None], ts[:, None] + np.arange(n_blocks * k)[None, :]]  # (n, blocks * k, P)
        w[:, H:] = -1  # the last block's steps beyond the window
        w = w.reshape(len(ts), n_blocks, k, P).max(axis=2)
        return np.concatenate([w == 1, w == 2], axis=-1).reshape(len(ts), -1).astype(np.float32)

    def padded(days) -> np.ndarray:
        T = max(d.T for d in days) + n_blocks * k
        out = np.full((len(days), T, P), -1, dtype=np.int8)
        for i, d in enumerate(days):
            c = cell_classes(d)
            out[i, : c.shape[0]] = c
        return out

    rng = np.random.default_rng([a.seed, 0x5B0C])
    world = eval_world(train, ("features", "action_mask"))
    cc_train = padded(train)
    Xb, Wn, Y, M, S = [], [], [], [], []
    t0 = time.time()
    n_win = 0
    for i, d in enumerate(train):
        t, soc, cell, tgt = slew_demonstrations(d, a.fraction, a.states, True, rng)
        obs = world.observe_at(np.full_like(t, i), t, soc, cell)
        steps, inv = np.unique(t, return_inverse=True)
        Wn.append(window(cc_train, np.full_like(steps, i), steps) if a.window else np.zeros((len(steps), 0), np.float32))
        S.append(inv + n_win)
        n_win += len(steps)
        Xb.append(np.concatenate([obs["features"], eye[cell]], axis=1))
        Y.append(tgt)
        M.append(obs["action_mask"])
    Xb, Y, M, S, Wn = (torch.from_numpy(np.concatenate(x)) for x in (Xb, Y, M, S, Wn))
    print(f"{Xb.shape[0]} demonstrations, window {tuple(Wn.shape)}, {time.time() - t0:.0f} s", flush=True)

    class Net(nn.Module):
        """Two hidden layers; the window enters the first through its own weights (shared per step)."""

        def __init__(self, n_base: int, n_window: int, h: int, n_out: int):
            super().__init__()
            self.base = nn.Linear(n_base, h)
            self.win = nn.Linear(n_window, h, bias=False) if n_window else None
            self.rest = nn.Sequential(nn.ReLU(), nn.Linear(h, h), nn.ReLU(), nn.Linear(h, n_out))

        def forward(self, xb, xw):
            z = self.base(xb)
            return self.rest(z if self.win is None else z + self.win(xw))

    torch.manual_seed(a.seed)
    net = Net(Xb.shape[1], Wn.shape[1], a.hidden, sg.n_actions)
    opt = torch.optim.Adam(net.parameters(), lr=a.lr)
    N, bs = Xb.shape[0], 2048
    t0 = time.time()
    for ep in range(a.epochs):
        perm = torch.randperm(N)
        tot = acc = 0.0
        for s in range(0, N, bs):
            idx = perm[s: s + bs]
            z = net(Xb[idx], Wn[S[idx]]).masked_fill(~M[idx], NEG)
            loss = -(Y[idx] * torch.log_softmax(z, -1)).sum(-1).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss.detach()) * len(idx)
            acc += float((Y[idx].gather(1, z.argmax(-1, keepdim=True)) > 0).float().sum())
        print(f"epoch {ep}: loss {tot / N:.4f}, argmax optimal {acc / N:.4f}, {time.time() - t0:.0f} s", flush=True)
        if time.time() - t0 > a.seconds:
            break
    net.eval()

    class WindowClone(Planner):
        name, variant, observations = "bc", "slew", ("features", "action_mask", "cell")

        def bind(self, days) -> None:
            self.cc = padded(list(days))

        @torch.no_grad()
        def act(self, obs):
            xb = np.concatenate([obs["features"], eye[obs["cell"]]], axis=1)
            xw = (window(self.cc, obs["day"], obs["t"]) if a.window else np.zeros((len(xb), 0), np.float32))
            z = net(torch.from_numpy(xb), torch.from_numpy(xw))
            return z.masked_fill(~torch.from_numpy(obs["action_mask"]), -torch.inf).argmax(-1).numpy().astype(np.int64)

    res = evaluate_days(WindowClone(), bm.split("val"), bat, "val", variant=slew, path="rollout")
    print(f"validation, {a.scenario}: {mean_percent(res):.2f} % of the slew DP optimum "
          f"(days {', '.join(f'{r.percent_of_optimum:.2f}' for r in res)}; cells moved {', '.join(str(r.moved) for r in res)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
