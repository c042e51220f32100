"""torchrl transforms that add observation tables gathered by ``(day, t)`` (:mod:`dtlab.envs.features`).

* :class:`PooledLookahead` writes ``lookahead_pooled`` ``(B, 3, gh, gw) uint8``: exactly
  :func:`dtlab.algos.nets.pool_lookahead` of the world's ``lookahead`` image, computed from the pool's
  class rows (:func:`dtlab.envs.features.pool_steps`), so the env never builds the 20 kB image.
* :class:`RichFeatures` appends the 5 rich look-ahead columns of :mod:`dtlab.envs.features` to
  ``features`` (13 -> 18; a variant's wider features gain the same 5).

Both read only the ``day`` and ``t`` observations; they hold no dynamics.
"""

from __future__ import annotations

import torch
from torchrl.data import Bounded, Unbounded
from torchrl.envs.transforms import Transform

from dtlab.envs.features import N_RICH, pool_rich_table, pool_steps

POOLED_KEY = "lookahead_pooled"


def pooled_shape(image_shape, block) -> tuple[int, int, int]:
    """Shape ``(3, ceil(H / bt), ceil(W / bj))`` of a pooled ``(H, W)`` image."""
    H, W = int(image_shape[0]), int(image_shape[1])
    bt, bj = int(block[0]), int(block[1])
    return (3, -(-H // bt), -(-W // bj))


class PooledLookahead(Transform):
    """``(day, t) -> lookahead_pooled``: the pooled lookahead image of the step (module docstring).

    Args:
        pool: the env's scene pool (:attr:`dtlab.envs.targeting_env.DynamicTargetingEnv.pool`).
        block: ``(rows, columns)`` of a pooling block in pixels.
    """

    def __init__(self, pool, block=(8, 8)):
        super().__init__(in_keys=["day", "t"], out_keys=[POOLED_KEY])
        self.rows = pool.image_rows()
        self.stride = int(pool.image_stride)
        self.radius = int(pool.geometry.lookahead_radius)
        self.block = tuple(int(b) for b in block)
        self.image_shape = pool.image_shape

    def _call(self, td):
        base = (td["day"] * self.stride + td["t"]).reshape(-1).cpu().numpy()
        out = pool_steps(self.rows, base, self.radius, self.block)
        td.set(POOLED_KEY, torch.from_numpy(out).view(*td["t"].shape, *out.shape[1:]).to(td["t"].device))
        return td

    def forward(self, tensordict):
        """Apply to a TensorDict outside an env (a world's observations, a replay buffer's sample)."""
        return self._call(tensordict)

    def _reset(self, tensordict, tensordict_reset):
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec):
        spec = observation_spec["t"]
        shp = pooled_shape(self.image_shape, self.block)
        observation_spec[POOLED_KEY] = Bounded(0, self.block[0] * self.block[1], shape=(*spec.shape, *shp),
                                               dtype=torch.uint8, device=spec.device)
        return observation_spec


class RichFeatures(Transform):
    """``(features, day, t) -> features``: the world's features (the 13 BC features, and a
    timeline's extra features in the variants that have them) + the 5 rich columns of the step."""

    def __init__(self, pool, width: int | None = None):
        super().__init__(in_keys=["features", "day", "t"], out_keys=["features"])
        self.table = torch.from_numpy(pool_rich_table(pool))
        self.stride = int(pool.stride)
        self.width = width  # the world's feature width (read from the env's spec when it is wrapped)

    def _call(self, td):
        f = td["features"]
        if f.shape[-1] == (self.width or 13):  # not yet appended
            idx = (td["day"] * self.stride + td["t"]).reshape(-1).cpu()
            extra = self.table.index_select(0, idx).view(*f.shape[:-1], N_RICH).to(f.device)
            td.set("features", torch.cat([f, extra], dim=-1))
        return td

    def forward(self, tensordict):
        """Apply to a TensorDict outside an env (a world's observations, a replay buffer's sample)."""
        return self._call(tensordict)

    def _reset(self, tensordict, tensordict_reset):
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec):
        spec = observation_spec["features"]
        if self.width is None:
            self.width = int(spec.shape[-1])
        observation_spec["features"] = Unbounded(shape=(*spec.shape[:-1], self.width + N_RICH), dtype=spec.dtype,
                                                 device=spec.device)
        return observation_spec
