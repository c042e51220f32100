"""Synthetic scenes: spatially correlated random fields thresholded to the paper's class shares.

Real MODIS/GPM days cannot be downloaded here, so the embedded benchmark is synthetic (docs/model.md, docs/calibration.md).
A day is made by filtering white Gaussian noise in the Fourier domain with a Gaussian or power-law
spectrum (anisotropic: separate along-track and cross-track correlation lengths, in pixels), then
cutting the field at its own quantiles so that the class shares match the scenario exactly: the
lowest ``shares[0]`` of the field is class 0, the next ``shares[1]`` class 1, the top ``shares[2]``
class 2. Thresholding one field nests the classes (a convective core sits inside an anvil, clear
sky borders mid-cloud), as in the real data.

A full ``86_400 x 201`` day takes about a second; the result is a pure function of the arguments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft

from dtlab.envs.limits import check_scene_size
from dtlab.envs.scenarios import get_scenario
from dtlab.envs.scene import Scene

DAY_STEPS = 86_400
SWATH_WIDTH = 201
SPECTRA = ("gaussian", "powerlaw")


@dataclass(frozen=True)
class FieldSpec:
    """Statistics of a synthetic scene.

    Attributes:
        scale_along: correlation length along track, pixels (> 0).
        scale_cross: correlation length across track, pixels (> 0).
        spectrum: ``"gaussian"`` (one scale, smooth blobs) or ``"powerlaw"`` (multi-scale,
            ``|k|^-beta`` rolled off below ``1 / scale``).
        beta: power-law exponent of the power spectrum (only for ``"powerlaw"``).
    """

    scale_along: float = 20.0
    scale_cross: float = 20.0
    spectrum: str = "gaussian"
    beta: float = 3.0

    def __post_init__(self) -> None:
        if not (self.scale_along > 0 and self.scale_cross > 0):
            raise ValueError(f"field scales must be > 0, got along={self.scale_along}, cross={self.scale_cross}")
        if self.spectrum not in SPECTRA:
            raise ValueError(f"unknown spectrum {self.spectrum!r}; expected one of {SPECTRA}")
        if self.beta <= 0:
            raise ValueError(f"beta must be > 0, got {self.beta}")


def correlated_field(T: int, W: int, spec: FieldSpec, rng: np.random.Generator) -> np.ndarray:
    """A zero-mean correlated Gaussian field of shape ``(T, W)``, float32.

    The cross-track axis is padded by 1.5 correlation lengths on each side before filtering so
    that the periodic FFT barely couples the two swath edges (correlation across the 3-length gap
    is about 1 %); the along-track axis wraps (a day is long).
    """
    pad = int(min(1.5 * spec.scale_cross, 4 * W)) + 1
    Wp = sfft.next_fast_len(W + 2 * pad, real=True)
    noise = rng.standard_normal((T, Wp), dtype=np.float32)
    f = sfft.rfft2(noise, workers=-1)
    kt = np.fft.fftfreq(T).astype(np.float32)[:, None] * np.float32(2 * np.pi)
    kx = np.fft.rfftfreq(Wp).astype(np.float32)[None, :] * np.float32(2 * np.pi)
    k2 = (kt * np.float32(spec.scale_along)) ** 2 + (kx * np.float32(spec.scale_cross)) ** 2
    if spec.spectrum == "gaussian":
        amp = np.exp(np.float32(-0.25) * k2)  # sqrt of a Gaussian power spectrum exp(-k2 / 2)
    else:
        amp = (np.float32(1.0) + k2) ** np.float32(-spec.beta / 4.0)  # sqrt of (1 + k2)^(-beta/2)
    f *= amp
    field = sfft.irfft2(f, s=(T, Wp), workers=-1)[:, pad : pad + W]
    return np.ascontiguousarray(field, dtype=np.float32)


def threshold_to_shares(field: np.ndarray, shares: tuple[float, float, float]) -> np.ndarray:
    """Cut ``field`` at its quantiles so the class shares equal ``shares``; returns uint8 classes.

    Large fields take their quantiles from every third pixel (shares then match to ~1e-4).
    """
    flat = field.ravel()[::3] if field.size > 3_000_000 else field.ravel()
    n = flat.size
    k0 = int(round(shares[0] * n))
    k1 = int(round((shares[0] + shares[1]) * n))
    k0, k1 = min(max(k0, 0), n - 1), min(max(k1, 0), n - 1)
    part = np.partition(flat, (k0, k1))
    t0, t1 = part[k0], part[k1]
    classes = (field >= t0).astype(np.uint8)
    classes += field >= t1
    return classes


def generate_scene(
    scenario: str,
    T: int = DAY_STEPS,
    W: int = SWATH_WIDTH,
    seed: int = 0,
    spec: FieldSpec | None = None,
    name: str | None = None,
) -> Scene:
    """One synthetic scene of ``T`` steps and ``W`` columns, deterministic in ``seed``.

    Args:
        scenario: ``"cloud"`` or ``"storm"``; sets the class shares.
        T: steps (rows), ``>= 1``.
        W: cross-track pixels (columns), ``>= 1``.
        seed: integer seed; the same arguments always give the same scene.
        spec: field statistics (:class:`FieldSpec`); defaults to ``FieldSpec()``.
        name: label for reports; defaults to ``"{scenario}-s{seed}"``.
    """
    sc = get_scenario(scenario)
    if T < 1 or W < 1:
        raise ValueError(f"scene shape must be positive, got T={T}, W={W}")
    check_scene_size(T, W)
    spec = spec or FieldSpec()
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5CE7E]))
    field = correlated_field(T, W, spec, rng)
    classes = threshold_to_shares(field, sc.shares)
    meta = {"pixel_km": 7.0, "source": f"synthetic:{spec.spectrum}:{spec.scale_along}x{spec.scale_cross}", "seed": int(seed)}
    return Scene(classes, scenario, meta, name or f"{scenario}-s{seed}")

