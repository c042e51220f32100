"""Networks and observation pre-processing of the deep learners (:mod:`dtlab.algos.dqn`, :mod:`dtlab.algos.ppo`).

Every network here has the same *split* shape, so that a planner can evaluate it on all
``T * n_soc`` states of a day cheaply (``T`` up to 86,400 steps, ``n_soc = 101``)::

    out(t, soc) = head( relu( A[t] + S[soc] ) )      A = step_part(step input of t)   (T, H1)
                                                     S = soc / capacity * w_soc        (n_soc, H1)

* ``step_part`` sees only what does not depend on the battery: for the feature input the 12
  scene features of the step (the 13-dim BC vector minus its SOC column), for the image input the
  CNN embedding of the pooled lookahead image. It runs once per step.
* the SOC enters the first hidden layer linearly (exactly as the first ``nn.Linear`` of an MLP on
  ``[soc, step input]`` would), so a forward pass on a batch of observations and the split table
  evaluation compute the same numbers.

Observations
------------
``features`` input: the env's ``features`` key ``(..., 13) float32`` = ``[SOC / capacity, presence
of each class in the primary disk (3), presence in the lookahead view (3), fraction of each class
in the primary disk (3), fraction in the lookahead view (3)]`` (docs/model.md).

``image`` input: the env's ``soc`` key ``(..., 1)`` and the lookahead class image ``(..., 101, 201)
uint8`` (row ``dt`` = steps ahead, column ``R_L + dj``; 255 outside the view / scene) turned into
per-class pixel *counts* on a coarse grid by :func:`pool_lookahead`: the image is padded with 255 to
a multiple of ``block = (bt, bj)`` and every ``bt x bj`` block holds how many of its pixels are of
class 0, 1 and 2: ``(..., 3, ceil(101 / bt), ceil(201 / bj)) uint8`` (default ``(8, 8)`` ->
``(3, 13, 26)``). The network divides the counts by ``bt * bj`` (class fractions per block, one-hot
averaged), so the input is the one-hot image at a lower resolution: no hand-made feature enters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

N_CLASSES = 3


# ----------------------------------------------------------------------------------------------
# image pre-processing
# ----------------------------------------------------------------------------------------------
def pooled_shape(image_shape: Sequence[int], block: Sequence[int]) -> tuple[int, int, int]:
    """Shape ``(3, ceil(H / bt), ceil(W / bj))`` of :func:`pool_lookahead` for an ``(H, W)`` image."""
    H, W = int(image_shape[0]), int(image_shape[1])
    bt, bj = int(block[0]), int(block[1])
    return (N_CLASSES, math.ceil(H / bt), math.ceil(W / bj))


def pool_lookahead(img: torch.Tensor, block: Sequence[int]) -> torch.Tensor:
    """Per-class pixel counts of a class image on a grid of ``block`` pixels.

    Args:
        img: ``(..., H, W) uint8`` class image (0, 1, 2; anything else counts as no data).
        block: ``(bt, bj)`` block size in pixels (``bt * bj <= 255``).
    Returns:
        ``(..., 3, ceil(H / bt), ceil(W / bj)) uint8``: count of class ``k`` pixels in each block.
    """
    bt, bj = int(block[0]), int(block[1])
    if bt * bj > 255:
        raise ValueError(f"block {tuple(block)} holds more than 255 pixels; counts would overflow uint8")
    *lead, H, W = img.shape
    _, gh, gw = pooled_shape((H, W), block)
    x = img.reshape(-1, H, W)
    if gh * bt != H or gw * bj != W:
        x = torch.nn.functional.pad(x, (0, gw * bj - W, 0, gh * bt - H), value=255)
    x = x.view(-1, gh, bt, gw, bj)
    out = torch.stack([(x == k).sum(dim=(2, 4), dtype=torch.int32) for k in range(N_CLASSES)], dim=1)
    return out.to(torch.uint8).view(*lead, N_CLASSES, gh, gw)


# ----------------------------------------------------------------------------------------------
# networks
# ----------------------------------------------------------------------------------------------
def _mlp(dims: Sequence[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(int(dims[i]), int(dims[i + 1])))
        if i < len(dims) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def linear_chain(linears):
    """The MLP of ``linears`` (ReLU between them, none after the last) as a function of ``x (N, in)``:
    each layer one ``addmm`` on views of its weights taken now, each ReLU in place, no modules
    called. The same numbers as the ``nn.Sequential`` (``nn.Linear`` is that ``addmm``), at a
    fraction of its per-call cost; call it under ``torch.no_grad()``."""
    layers = [(m.bias, m.weight.T) for m in linears]
    hidden, (b_out, W_out) = layers[:-1], layers[-1]

    def forward(x: torch.Tensor) -> torch.Tensor:
        for b, W in hidden:
            x = torch.addmm(b, x, W).clamp_(min=0)
        return torch.addmm(b_out, x, W_out)

    return forward


class SplitHead(nn.Module):
    """MLP on ``[soc, embedding]`` with the first layer split into a SOC part and a step part.

    ``forward(soc (N, 1), emb (N, E)) -> (N, n_out)``; ``hidden`` = widths of the hidden layers
    (at least one). :meth:`table` evaluates all ``(step, SOC)`` pairs of a grid.
    """

    def __init__(self, n_emb: int, hidden: Sequence[int], n_out: int):
        super().__init__()
        hidden = [int(h) for h in hidden]
        if not hidden or any(h <= 0 for h in hidden):
            raise ValueError(f"hidden must be a non-empty list of positive widths, got {list(hidden)!r}")
        self.first = nn.Linear(1 + int(n_emb), hidden[0])
        self.rest = _mlp([*hidden, int(n_out)])
        self.n_out = int(n_out)

    def forward(self, soc: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.first(torch.cat([soc, emb], dim=-1)))
        return self.rest(h)

    def _rest_fn(self):
        """``self.rest`` as :func:`linear_chain` (the same numbers; call it under ``torch.no_grad()``)."""
        return linear_chain([m for m in self.rest if isinstance(m, nn.Linear)])

    def pairs_fn(self):
        """:meth:`pairs` as a function with the weights' views taken once, for a frozen net that
        acts step by step (the same operations on the same tensors: the same numbers; call it
        under ``torch.no_grad()``)."""
        W, b = self.first.weight, self.first.bias
        W_emb, w_soc = W[:, 1:].T, W[:, 0]
        rest = self._rest_fn()

        def pairs(emb: torch.Tensor, soc: torch.Tensor) -> torch.Tensor:
            return rest((torch.addmm(b, emb, W_emb) + soc[:, None] * w_soc).clamp_(min=0))

        return pairs

    @torch.no_grad()
    def pairs(self, emb: torch.Tensor, soc: torch.Tensor) -> torch.Tensor:
        """``(N, n_out)``: outputs at the pairs ``emb (N, E)``, ``soc (N,)``, computed exactly as
        :meth:`table` computes each of its entries (so a policy acting on observations and its
        action table agree to the bit)."""
        return self.pairs_fn()(emb, soc)

    @torch.no_grad()
    def table(self, emb: torch.Tensor, soc: torch.Tensor, chunk: int = 2048) -> torch.Tensor:
        """``(T, n_soc, n_out)``: outputs at every pair of ``emb (T, E)`` and ``soc (n_soc,)`` (in [0, 1])."""
        W, b = self.first.weight, self.first.bias  # (H1, 1 + E)
        A = torch.addmm(b, emb, W[:, 1:].T)  # (T, H1)
        S = soc[:, None] * W[:, 0]  # (n_soc, H1)
        T, H1 = A.shape
        rest = self._rest_fn()
        out = torch.empty(T, soc.shape[0], self.n_out)
        for i in range(0, T, chunk):
            h = (A[i : i + chunk, None, :] + S).clamp_(min=0).view(-1, H1)
            out[i : i + chunk] = rest(h).view(-1, soc.shape[0], self.n_out)
        return out


class FeatureNet(nn.Module):
    """``features (N, 13) -> (N, n_out)``: the 12 scene features pass as the embedding; column 0 is SOC."""

    def __init__(self, n_features: int = 13, hidden: Sequence[int] = (64, 64), n_out: int = 2):
        super().__init__()
        self.n_features = int(n_features)
        self.head = SplitHead(self.n_features - 1, hidden, n_out)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        lead = features.shape[:-1]
        f = features.reshape(-1, self.n_features)
        return self.head(f[:, :1], f[:, 1:]).view(*lead, -1)

    def embed(self, step_features: torch.Tensor) -> torch.Tensor:
        """``(T, 12) -> (T, 12)``: the step part of the input (identity for this network)."""
        return step_features


class ImageNet(nn.Module):
    """``(soc (N, 1), pooled (N, 3, gh, gw) uint8) -> (N, n_out)``: a small CNN embeds the image.

    Encoder: ``len(channels)`` blocks of ``Conv2d(3x3, stride 2, padding 1) + ReLU`` on the class
    fractions (counts / block area), flattened, then ``Linear -> embed`` + ReLU (``encoder="linear"``:
    no conv blocks, the flattened fractions go straight into that linear layer). ``pixels``: the
    input per block is the class fraction (``fraction``), whether the class occurs at all
    (``presence``: a single class-2 pixel decides the reward of a sample but is 1/64 of a block's
    fraction), or both stacked (``both``, 6 channels). The head is a
    :class:`SplitHead` on ``[soc, embedding]``.
    """

    def __init__(self, pooled: Sequence[int], block_area: int, channels: Sequence[int] = (16, 32), embed: int = 64,
                 hidden: Sequence[int] = (64,), n_out: int = 2, encoder: str = "conv",
                 pixels: str = "fraction"):
        super().__init__()
        c, gh, gw = (int(x) for x in pooled)
        self.pooled = (c, gh, gw)
        self.block_area = float(block_area)
        if encoder not in ("conv", "linear"):
            raise ValueError(f"unknown image encoder {encoder!r}; expected 'conv' or 'linear'")
        if pixels not in ("fraction", "presence", "both"):
            raise ValueError(f"unknown image pixels {pixels!r}; expected 'fraction', 'presence' or 'both'")
        self.pixels = pixels
        if pixels == "both":
            c = 2 * c
        layers: list[nn.Module] = []
        for ch in (channels if encoder == "conv" else ()):
            layers += [nn.Conv2d(c, int(ch), 3, stride=2, padding=1), nn.ReLU()]
            c = int(ch)
            gh, gw = (gh + 1) // 2, (gw + 1) // 2
        layers += [nn.Flatten(), nn.Linear(c * gh * gw, int(embed)), nn.ReLU()]
        self.encoder = nn.Sequential(*layers)
        self.head = SplitHead(int(embed), hidden, n_out)

    def embed(self, pooled: torch.Tensor) -> torch.Tensor:
        """``(N, 3, gh, gw) uint8 -> (N, embed)``."""
        x = pooled.reshape(-1, *self.pooled).to(torch.float32)
        if self.pixels == "fraction":
            x = x / self.block_area
        elif self.pixels == "presence":
            x = (x > 0).to(torch.float32)
        else:
            x = torch.cat([x / self.block_area, (x > 0).to(torch.float32)], dim=1)
        return self.encoder(x)

    def forward(self, soc: torch.Tensor, pooled: torch.Tensor) -> torch.Tensor:
        lead = soc.shape[:-1]
        e = self.embed(pooled)
        return self.head(soc.reshape(-1, 1), e).view(*lead, -1)


def build_net(arch: dict) -> nn.Module:
    """The network described by ``arch`` (as stored in a model file)."""
    kind = arch["input"]
    if kind == "features":
        return FeatureNet(arch.get("n_features", 13), arch["hidden"], arch["n_out"])
    if kind == "image":
        return ImageNet(arch["pooled"], arch["block_area"], arch["channels"], arch["embed"], arch["hidden"], arch["n_out"],
                        arch.get("encoder", "conv"), arch.get("pixels", "fraction"))
    raise ValueError(f"unknown network input {kind!r}; expected 'features' or 'image'")
