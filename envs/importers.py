"""Real data into scenes: MODIS cloud masks (MOD35_L2 / MYD35_L2), GPM DPR precipitation types
(2A-DPR) and IMERG rain rates along an orbit's ground track (docs/data.md).

Every importer returns :class:`~dtlab.envs.scene.Scene` objects of the scene contract (7 km pixels,
``W = 201`` columns with the track at column 100, no data = 255) with ``source``, ``lat`` and
``lon`` (the ground track, one value per row) in their metadata. A file of the wrong format, or a
damaged one, raises :class:`DataFormatError` (one line naming the file). The readers need the
``data`` extra: ``pip install 'dtlab[data]'`` (``pyhdf``, ``h5py``, ``sgp4``).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import Sequence

import numpy as np

from dtlab.envs.files import check_regular_file
from dtlab.envs.limits import check_limit
from dtlab.envs.scenarios import NO_DATA
from dtlab.envs.scene import Scene, SceneError

SWATH = 201
FORMATS = ("mod35", "gpm-dpr", "imerg")


class DataFormatError(SceneError):
    """A product file that cannot be imported: wrong format, damaged, missing a field (one line)."""


@dataclass(frozen=True)
class Mod35Rule:
    """MOD35 1 km -> 7 km: a block is *no data* if less than ``min_determined`` of its 49 pixels are
    determined; else clear (2) if the clear share (probably + confidently clear, of the determined
    pixels) is ``>= clear_high``, mid-cloud (1) if ``>= clear_mid``, cloud (0) otherwise."""

    clear_high: float = 0.9
    clear_mid: float = 0.5
    min_determined: float = 0.5

    def __post_init__(self):
        if not (0 <= self.clear_mid <= self.clear_high <= 1 and 0 <= self.min_determined <= 1):
            raise ValueError(f"MOD35 thresholds must satisfy 0 <= clear_mid <= clear_high <= 1, got {self}")


@dataclass(frozen=True)
class RainRule:
    """IMERG rain rate (mm/h) -> storm classes: ``>= core`` convective core (2), ``>= anvil`` rainy
    anvil (1), below: no storm (0); fill values and NaN: no data."""

    anvil: float = 0.5
    core: float = 10.0

    def __post_init__(self):
        if not (0 <= self.anvil <= self.core < float("inf")):
            raise ValueError(f"rain thresholds must satisfy 0 <= anvil <= core < inf, got {self}")


def pad_swath(classes: np.ndarray, width: int = SWATH) -> np.ndarray:
    """``(T, w)`` classes centred in ``(T, width)`` columns padded with no data (cropped if wider)."""
    T, w = classes.shape
    out = np.full((T, width), NO_DATA, dtype=np.uint8)
    if w >= width:
        lo = (w - width) // 2
        out[:] = classes[:, lo: lo + width]
    else:
        lo = (width - w) // 2
        out[:, lo: lo + w] = classes
    return out


def _nearest(n_src: int, src_km: float, dst_km: float) -> np.ndarray:
    """Indices of the source samples (spacing ``src_km``) nearest to each output sample (``dst_km``)."""
    n_dst = max(1, int(n_src * src_km // dst_km))
    return np.minimum(np.rint(np.arange(n_dst) * dst_km / src_km).astype(np.int64), n_src - 1)


# ------------------------------------------------------------------------------------------------ MOD35
def mod35_classes(cloud_mask_byte0: np.ndarray, rule: Mod35Rule = Mod35Rule()) -> np.ndarray:
    """Byte 0 of ``Cloud_Mask`` ``(along, across)`` at 1 km -> classes ``(along // 7, across // 7)``.

    Bit 0: determined; bits 2-1: 00 cloudy, 01 uncertain, 10 probably clear, 11 confidently clear.
    """
    b = cloud_mask_byte0.astype(np.uint8)
    A, C = (b.shape[0] // 7) * 7, (b.shape[1] // 7) * 7
    b = b[:A, :C]
    det = (b & 1).astype(bool)
    clear = det & (((b >> 1) & 3) >= 2)
    blocks = lambda x: x.reshape(A // 7, 7, C // 7, 7).sum(axis=(1, 3))  # noqa: E731
    n_det, n_clear = blocks(det), blocks(clear)
    share = n_clear / np.maximum(n_det, 1)
    out = np.where(share >= rule.clear_high, 2, np.where(share >= rule.clear_mid, 1, 0)).astype(np.uint8)
    out[n_det < rule.min_determined * 49] = NO_DATA
    return out


def read_mod35(path: str | Path, rule: Mod35Rule = Mod35Rule()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One MOD35_L2 / MYD35_L2 granule (HDF4): ``(classes (T, 201), lat (T,), lon (T,))``."""
    path = check_regular_file(path, "MOD35 (HDF4)")
    try:
        from pyhdf.error import HDF4Error
        from pyhdf.SD import SD, SDC
    except ImportError:
        raise DataFormatError("importing MOD35 needs pyhdf: pip install 'dtlab[data]'") from None
    try:
        sd = SD(str(path), SDC.READ)
    except HDF4Error as exc:
        raise DataFormatError(f"{path}: not a readable HDF4 file ({exc}); expected a MOD35_L2 granule") from None
    try:
        names = sd.datasets()
        for need in ("Cloud_Mask", "Latitude", "Longitude"):
            if need not in names:
                raise DataFormatError(f"{path}: no {need!r} dataset; expected a MOD35_L2 / MYD35_L2 granule")
        cm = _hdf4_dataset(sd, "Cloud_Mask", path, 3)
        lat5, lon5 = _hdf4_dataset(sd, "Latitude", path, 2), _hdf4_dataset(sd, "Longitude", path, 2)
    except HDF4Error as exc:
        raise DataFormatError(f"{path}: damaged HDF4 file ({exc})") from None
    finally:
        sd.end()
    if cm.dtype.kind not in INTEGER:
        raise DataFormatError(f"{path}: Cloud_Mask has dtype {cm.dtype}, expected bytes of bit flags")
    for key, arr in (("Latitude", lat5), ("Longitude", lon5)):
        if arr.dtype.kind not in NUMBER or not np.isfinite(arr).all():
            raise DataFormatError(f"{path}: {key} must hold finite numbers")
    classes = pad_swath(mod35_classes(cm[0], rule))
    T = classes.shape[0]
    rows5 = np.minimum((7 * np.arange(T) + 3) // 5, lat5.shape[0] - 1)  # the 5 km row under each 7 km row
    mid = lat5.shape[1] // 2
    return classes, lat5[rows5, mid].astype(np.float64), lon5[rows5, mid].astype(np.float64)


def _hdf4_dataset(sd, key: str, path: Path, ndim: int) -> np.ndarray:
    """HDF4 dataset ``key`` with ``ndim`` non-empty dimensions, its size checked against the read
    cap before it is read (``DataFormatError`` naming the file and the dataset)."""
    from dtlab.envs.files import max_file_bytes

    sds = sd.select(key)
    _name, rank, dims, _type, _nattrs = sds.info()
    dims = [int(d) for d in np.atleast_1d(dims)]
    if rank != ndim or len(dims) != ndim:
        raise DataFormatError(f"{path}: {key} has {rank} dimensions {tuple(dims)}, expected {ndim}")
    if 0 in dims:
        raise DataFormatError(f"{path}: {key} is empty (shape {tuple(dims)})")
    if float(np.prod(dims, dtype=np.float64)) * 8 > max_file_bytes():
        raise DataFormatError(f"{path}: {key} declares {tuple(dims)}, over the read cap (raise $DTLAB_MAX_FILE_MB to read it)")
    return np.asarray(sds.get())


def import_mod35(paths: Sequence[str | Path], rule: Mod35Rule = Mod35Rule(), name: str | None = None) -> Scene:
    """Consecutive MOD35 granules (in the order given) stitched into one cloud scene along track."""
    if not paths:
        raise DataFormatError("mod35: no files given")
    parts = [read_mod35(p, rule) for p in paths]
    classes = np.concatenate([c for c, _, _ in parts])
    lat = np.concatenate([la for _, la, _ in parts])
    lon = np.concatenate([lo for _, _, lo in parts])
    src = "mod35:" + ",".join(Path(p).name for p in paths)
    return Scene(classes, "cloud", {"source": src, "lat": lat, "lon": lon, "pixel_km": 7.0}, name or Path(paths[0]).stem)


# ------------------------------------------------------------------------------------------------ GPM DPR
DPR_FILL = -9999


def dpr_classes(type_precip: np.ndarray, flag_anvil: np.ndarray | None = None) -> np.ndarray:
    """``FS/CSF/typePrecip`` ``(scan, ray)`` (and ``flagAnvil``) -> storm classes at the footprints.

    ``typePrecip // 10**7``: 2 convective -> core (2); 1 stratiform, 3 other, or ``flagAnvil > 0``
    -> anvil (1); no rain (``-1111`` or 0) -> none (0); other negative values (fill) -> no data.
    """
    tp = np.asarray(type_precip).astype(np.int64)
    major = np.where(tp > 0, tp // 10**7, 0)
    out = np.zeros(tp.shape, dtype=np.uint8)
    out[(major == 1) | (major == 3)] = 1
    if flag_anvil is not None:
        out[(np.asarray(flag_anvil) > 0) & (major != 2)] = 1
    out[major == 2] = 2
    out[(tp < 0) & (tp != -1111)] = NO_DATA
    return out


def _h5(path: Path, what: str):
    try:
        import h5py
    except ImportError:
        raise DataFormatError(f"importing {what} needs h5py: pip install 'dtlab[data]'") from None
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise DataFormatError(f"{path}: not a readable HDF5 file ({str(exc).splitlines()[0]}); expected {what}") from None


#: dtype kinds (numpy ``dtype.kind``) a field may have: integers, floats
INTEGER, NUMBER = "iu", "iuf"


def read_dataset(h, key: str, path: Path, kinds: str, ndim: int | None = None, required: bool = True,
                 finite: bool = False, int32: bool = False, rows: slice | int | None = None):
    """Dataset ``key`` of the open HDF5 file ``h``, checked before it is read (``DataFormatError``
    naming the file, the dataset and what was expected): it exists (``None`` if not ``required``),
    its link resolves, it is a dataset (not a group), stored in this file (not external or
    virtual), of a dtype kind in ``kinds``, of ``ndim`` dimensions none of them empty, and within
    the read cap (:func:`dtlab.envs.files.max_file_bytes`) before any allocation. After reading:
    ``finite`` refuses NaN and infinities, ``int32`` values outside the int32 range. ``rows``
    reads only those rows of the first axis."""
    import h5py

    from dtlab.envs.files import max_file_bytes

    try:
        obj = h.get(key)
    except (RuntimeError, OSError, KeyError, ValueError) as exc:
        raise DataFormatError(f"{path}: {key}: its link cannot be followed ({str(exc).splitlines()[0]})") from None
    if obj is None:
        if not required:
            return None
        raise DataFormatError(f"{path}: missing dataset {key}")
    if not isinstance(obj, h5py.Dataset):
        raise DataFormatError(f"{path}: {key} is a {type(obj).__name__.lower()}, expected a dataset")
    if obj.is_virtual or obj.external:
        raise DataFormatError(f"{path}: {key} is stored outside the file ({'virtual' if obj.is_virtual else 'external'}); "
                              "expected its data in the file")
    if obj.dtype.kind not in kinds or obj.dtype.fields is not None:
        want = {"iu": "integers", "iuf": "numbers"}.get(kinds, kinds)
        raise DataFormatError(f"{path}: {key} has dtype {obj.dtype}, expected {want}")
    if ndim is not None and obj.ndim != ndim:
        raise DataFormatError(f"{path}: {key} has {obj.ndim} dimensions {obj.shape}, expected {ndim}")
    if obj.size == 0 or 0 in obj.shape:
        raise DataFormatError(f"{path}: {key} is empty (shape {obj.shape})")
    shape = list(obj.shape)
    if rows is not None:
        shape[0] = len(range(obj.shape[0])[rows]) if isinstance(rows, slice) else 1
    nbytes = int(np.prod(shape, dtype=np.float64)) * obj.dtype.itemsize
    if nbytes > max_file_bytes():
        raise DataFormatError(f"{path}: {key} declares {obj.shape} of {obj.dtype} ({nbytes / 2**20:,.0f} MiB), over the "
                              f"{max_file_bytes() / 2**20:,.0f} MiB read cap (raise $DTLAB_MAX_FILE_MB to read it)")
    try:
        data = obj[()] if rows is None else obj[rows]
    except (OSError, RuntimeError, ValueError) as exc:
        raise DataFormatError(f"{path}: {key}: damaged data ({str(exc).splitlines()[0]})") from None
    data = np.asarray(data)
    if finite and data.dtype.kind == "f" and not np.isfinite(data).all():
        raise DataFormatError(f"{path}: {key} holds NaN or infinite values, expected finite numbers")
    if int32 and data.size and (data.min() < -(2**31) or data.max() >= 2**31):
        raise DataFormatError(f"{path}: {key} holds values outside the int32 range of its product's codes")
    return data


def import_dpr(path: str | Path, swath: str = "FS", name: str | None = None) -> Scene:
    """One GPM 2A-DPR granule (HDF5) as a storm scene: footprints (about 5 km, 49 across) resampled
    to 7 km by nearest footprint, the narrow swath centred and padded with no data (DPR alone cannot
    fill the lookahead view: docs/data.md)."""
    path = check_regular_file(path, "GPM 2A-DPR (HDF5)")
    with _h5(path, "a GPM 2A-DPR granule") as h:
        try:
            tp = read_dataset(h, f"{swath}/CSF/typePrecip", path, INTEGER, 2, int32=True)
            anvil = read_dataset(h, f"{swath}/CSF/flagAnvil", path, INTEGER, 2, required=False)
            lat = read_dataset(h, f"{swath}/Latitude", path, NUMBER, 2, finite=True)
            lon = read_dataset(h, f"{swath}/Longitude", path, NUMBER, 2, finite=True)
        except DataFormatError as exc:
            raise DataFormatError(f"{exc}; expected a GPM 2A-DPR granule ({swath}/CSF/typePrecip, {swath}/Latitude ...)") from None
        except OSError as exc:
            raise DataFormatError(f"{path}: damaged HDF5 file ({str(exc).splitlines()[0]})") from None
    for key, arr in (("Latitude", lat), ("Longitude", lon), ("CSF/flagAnvil", anvil)):
        if arr is not None and arr.shape != tp.shape:
            raise DataFormatError(f"{path}: typePrecip {tp.shape} and {key} {arr.shape} must be the same (scan, ray) grid")
    foot = dpr_classes(tp, anvil)
    rows, cols = _nearest(tp.shape[0], 5.0, 7.0), _nearest(tp.shape[1], 5.0, 7.0)
    classes = pad_swath(foot[np.ix_(rows, cols)])
    mid = tp.shape[1] // 2
    meta = {"source": f"gpm-dpr:{path.name}", "lat": lat[rows, mid].astype(np.float64),
            "lon": lon[rows, mid].astype(np.float64), "pixel_km": 7.0}
    return Scene(classes, "storm", meta, name or path.stem)


# ------------------------------------------------------------------------------------------------ IMERG
IMERG_FILL = -9999.9
#: 2100-01-01 in seconds since 1970: IMERG's time axis and ``--start`` must lie before it
MAX_EPOCH_SECONDS = 4_102_444_800


def rain_classes(rate: np.ndarray, rule: RainRule = RainRule()) -> np.ndarray:
    """Rain rate (mm/h) -> storm classes; fill (< 0) and NaN -> no data."""
    r = np.asarray(rate, dtype=np.float64)
    out = np.where(r >= rule.core, 2, np.where(r >= rule.anvil, 1, 0)).astype(np.uint8)
    out[~np.isfinite(r) | (r < 0)] = NO_DATA
    return out


def import_imerg(path: str | Path, rule: RainRule = RainRule(), seconds: int = 1800, start: datetime | None = None,
                 tle: tuple[str, str] | None = None, name: str | None = None) -> Scene:
    """One IMERG 3B-HHR file sampled along a ground track: ``seconds`` rows (one per second, from the
    file's start time unless ``start`` is given) of 201 pixels 7 km apart perpendicular to the track
    of the default orbit (705 km sun-synchronous, ascending node at 0° longitude at ``start``) or of
    ``tle``; each pixel takes the class of the 0.1° cell it falls in (no data off the grid: a cut
    or regional file gives no data wherever the track leaves it)."""
    from dtlab.envs.orbit import cross_track_points, default_satellite, nadir_track, tle_satellite

    path = check_regular_file(path, "IMERG 3B-HHR (HDF5)")
    try:
        check_limit("steps", int(seconds), "--seconds (track steps)")
    except ValueError as exc:
        raise DataFormatError(str(exc)) from None
    with _h5(path, "an IMERG 3B-HHR file") as h:
        try:
            glat = read_dataset(h, "Grid/lat", path, NUMBER, 1, finite=True).astype(np.float64)
            glon = read_dataset(h, "Grid/lon", path, NUMBER, 1, finite=True).astype(np.float64)
            time = read_dataset(h, "Grid/time", path, NUMBER, 1, required=False, finite=True)
            rate = read_dataset(h, "Grid/precipitation", path, NUMBER, 3, rows=slice(0, 1))  # the first half hour
        except DataFormatError as exc:
            raise DataFormatError(f"{exc}; expected an IMERG 3B-HHR file (Grid/precipitation, Grid/lat, Grid/lon)") from None
        except OSError as exc:
            raise DataFormatError(f"{path}: damaged HDF5 file ({str(exc).splitlines()[0]})") from None
    if rate.shape[1:] != (glon.size, glat.size):
        raise DataFormatError(f"{path}: Grid/precipitation must be (time, lon, lat) = (*, {glon.size}, {glat.size}), "
                              f"got {rate.shape}")
    for key, axis in (("Grid/lat", glat), ("Grid/lon", glon)):
        if axis.size > 1 and not (np.diff(axis) > 0).all():
            raise DataFormatError(f"{path}: {key} must increase along the grid")
    if start is None:
        t0 = float(time[0]) if time is not None else 0.0
        if not 0 <= t0 < MAX_EPOCH_SECONDS:
            raise DataFormatError(f"{path}: Grid/time starts at {t0:g} s, outside 1970..2100 (seconds since 1970)")
        start = datetime(1970, 1, 1, tzinfo=timezone.utc) + timedelta(seconds=int(t0))
    sat = tle_satellite(*tle) if tle is not None else default_satellite(start)
    lat, lon = nadir_track(sat, start, int(seconds))
    qlat, qlon = cross_track_points(lat, lon, SWATH, 7.0)
    dlat = (glat[-1] - glat[0]) / max(glat.size - 1, 1) if glat.size > 1 else 0.1
    dlon = (glon[-1] - glon[0]) / max(glon.size - 1, 1) if glon.size > 1 else 0.1
    i = np.rint((qlon - glon[0]) / dlon).astype(np.int64)
    j = np.rint((qlat - glat[0]) / dlat).astype(np.int64)
    inside = (i >= 0) & (i < glon.size) & (j >= 0) & (j < glat.size)
    cls = rain_classes(rate[0], rule)
    classes = np.full(qlat.shape, NO_DATA, dtype=np.uint8)
    classes[inside] = cls[i[inside], j[inside]]
    meta = {"source": f"imerg:{path.name}", "lat": lat, "lon": lon, "pixel_km": 7.0}
    return Scene(classes, "storm", meta, name or path.stem)
