"""Ground tracks from an orbit (``sgp4``): one nadir point per second and the cross-track line of
pixels at each, for sampling gridded products (IMERG) into scenes (docs/data.md).

The default orbit is the paper's: circular, 705 km, sun-synchronous (inclination 98.2°), so the
track reaches about 81.8° of latitude and a revolution takes about 98.8 minutes. A user's TLE
replaces it. Positions are geocentric on a sphere of radius 6371 km (a pixel is 7 km).
"""

from __future__ import annotations

import math
from datetime import datetime, timezone

import numpy as np

EARTH_RADIUS_KM = 6371.0
MU_KM3_S2 = 398600.4418
DEFAULT_ALTITUDE_KM = 705.0
DEFAULT_INCLINATION_DEG = 98.2


class OrbitError(ValueError):
    """An orbit that cannot be built (a bad TLE, a bad altitude); one line."""


def _sgp4():
    try:
        from sgp4.api import WGS72, Satrec, jday
    except ImportError:
        raise OrbitError("the orbit needs the sgp4 package: pip install 'dtlab[data]'") from None
    return WGS72, Satrec, jday


def default_satellite(epoch: datetime, altitude_km: float = DEFAULT_ALTITUDE_KM,
                      inclination_deg: float = DEFAULT_INCLINATION_DEG):
    """An ``sgp4`` ``Satrec`` of a circular orbit at ``altitude_km``, epoch ``epoch`` (UTC)."""
    if not (100.0 <= altitude_km <= 40_000.0) or not (0.0 <= inclination_deg <= 180.0):
        raise OrbitError(f"orbit: altitude {altitude_km} km must be in [100, 40000] and inclination {inclination_deg} "
                         "in [0, 180] degrees")
    WGS72, Satrec, jday = _sgp4()
    a = EARTH_RADIUS_KM + altitude_km
    n_rad_min = math.sqrt(MU_KM3_S2 / a**3) * 60.0
    jd, fr = jday(epoch.year, epoch.month, epoch.day, epoch.hour, epoch.minute, epoch.second + epoch.microsecond / 1e6)
    sat = Satrec()
    sat.sgp4init(WGS72, "i", 1, jd + fr - 2433281.5, 0.0, 0.0, 0.0, 1e-7, 0.0, math.radians(inclination_deg), 0.0,
                 n_rad_min, 0.0)
    return sat


def tle_satellite(line1: str, line2: str):
    """An ``sgp4`` ``Satrec`` from a two-line element set (``OrbitError`` when it does not parse)."""
    _, Satrec, _ = _sgp4()
    try:
        sat = Satrec.twoline2rv(line1.rstrip(), line2.rstrip())
    except Exception as exc:  # noqa: BLE001 - sgp4 raises assorted errors on bad lines
        raise OrbitError(f"TLE: cannot parse ({exc})") from None
    if sat.error:
        raise OrbitError(f"TLE: sgp4 error {sat.error}")
    return sat


def _gmst(jd_ut1: np.ndarray) -> np.ndarray:
    """Greenwich mean sidereal time (radians) of Julian dates (IAU 1982)."""
    t = (jd_ut1 - 2451545.0) / 36525.0
    sec = 67310.54841 + (876600.0 * 3600 + 8640184.812866) * t + 0.093104 * t**2 - 6.2e-6 * t**3
    return np.mod(np.radians(sec / 240.0), 2 * np.pi)


def nadir_track(sat, start: datetime, seconds: int) -> tuple[np.ndarray, np.ndarray]:
    """``(lat, lon)`` in degrees, ``(seconds,)`` each: the sub-satellite point every second from ``start``."""
    _, _, jday = _sgp4()
    if seconds < 1:
        raise OrbitError(f"track: seconds must be >= 1, got {seconds}")
    jd0, fr0 = jday(start.year, start.month, start.day, start.hour, start.minute, start.second)
    fr = fr0 + np.arange(seconds) / 86400.0
    jd = np.full(seconds, jd0)
    err, r, _ = sat.sgp4_array(jd, fr)
    if np.any(err):
        raise OrbitError(f"track: sgp4 error {int(err[err != 0][0])} (the orbit decayed or the TLE is out of range)")
    gmst = _gmst(jd + fr)
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    lon = np.degrees(np.arctan2(y, x) - gmst)
    lat = np.degrees(np.arctan2(z, np.hypot(x, y)))
    return lat, (lon + 180.0) % 360.0 - 180.0


def period_minutes(sat) -> float:
    """Orbital period of ``sat`` in minutes (from its mean motion)."""
    return 2 * math.pi / sat.no_kozai


def cross_track_points(lat: np.ndarray, lon: np.ndarray, width: int = 201, pixel_km: float = 7.0):
    """``(lat, lon)`` ``(T, width)`` of the pixels across the track: column ``width // 2`` is nadir,
    column ``j`` lies ``(j - width // 2) * pixel_km`` along the great circle perpendicular to the
    track (positive to the right of the direction of flight)."""
    la, lo = np.radians(lat), np.radians(lon)
    p = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=1)  # (T, 3) unit vectors
    v = np.gradient(p, axis=0)  # direction of flight
    v -= (v * p).sum(1, keepdims=True) * p
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    right = np.cross(v, p)  # east when flying north
    ang = (np.arange(width) - width // 2) * pixel_km / EARTH_RADIUS_KM
    q = np.cos(ang)[None, :, None] * p[:, None, :] + np.sin(ang)[None, :, None] * right[:, None, :]
    qlat = np.degrees(np.arcsin(np.clip(q[..., 2], -1, 1)))
    qlon = np.degrees(np.arctan2(q[..., 1], q[..., 0]))
    return qlat, qlon


def utc(text: str) -> datetime:
    """A UTC time from ISO text (``2000-06-01T00:00:00``), ``OrbitError`` otherwise."""
    try:
        t = datetime.fromisoformat(text)
    except ValueError:
        raise OrbitError(f"not an ISO time (YYYY-MM-DDTHH:MM:SS): {text!r}") from None
    t = t.replace(tzinfo=timezone.utc) if t.tzinfo is None else t.astimezone(timezone.utc)
    if not 1970 <= t.year < 2100:
        raise OrbitError(f"time {text!r} is outside 1970..2099 (the orbit propagator's range)")
    return t
