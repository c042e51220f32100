"""Real data: MOD35 (HDF4), GPM 2A-DPR and IMERG (HDF5) files written here in their real layouts
with known bit patterns import to exact classes; the orbit; the two real granules; bad files;
``dtlab render`` and ``dtlab reproduce --scenes``."""

from __future__ import annotations

from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

from dtlab.cli import main
from dtlab.envs.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared" / "data" / "gpm"
DPR_REAL = SHARED / "2A.GPM.DPR.V9-20211125.20140308-S220950-E234217.000144.V07A.HDF5"
IMERG_REAL = SHARED / "3B-HHR.MS.MRG.3IMERG.20000601-S000000-E002959.0000.V07A.HDF5"


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("dtlab: error:"), err
    return err


# ---------------------------------------------------------------- MOD35
# byte 0 of Cloud_Mask: bit 0 determined, bits 2-1 00 cloudy, 01 uncertain, 10 probably clear, 11 confident clear
CONFIDENT_CLEAR, PROBABLY_CLEAR, UNCERTAIN, CLOUDY, UNDETERMINED = 0b111, 0b101, 0b011, 0b001, 0b000


def _mod35_granule(path: Path, blocks: list[list[int]]) -> None:
    """A MOD35_L2 granule (HDF4) of 7x7 blocks; ``blocks[i][j]`` = number of clear pixels (of 49,
    the rest cloudy), or -1 for an undetermined block."""
    from pyhdf.SD import SD, SDC

    nb_a, nb_c = len(blocks), len(blocks[0])
    byte0 = np.zeros((7 * nb_a, 7 * nb_c), dtype=np.uint8)
    for i, row in enumerate(blocks):
        for j, n_clear in enumerate(row):
            blk = np.full(49, CLOUDY if n_clear >= 0 else UNDETERMINED, dtype=np.uint8)
            if n_clear > 0:
                blk[:n_clear] = CONFIDENT_CLEAR
                blk[: n_clear // 2] = PROBABLY_CLEAR  # both count as clear
            byte0[7 * i: 7 * i + 7, 7 * j: 7 * j + 7] = blk.reshape(7, 7)
    cm = np.zeros((6, *byte0.shape), dtype=np.int8)
    cm[0] = byte0.view(np.int8)
    sd = SD(str(path), SDC.WRITE | SDC.CREATE)
    ds = sd.create("Cloud_Mask", SDC.INT8, cm.shape)
    ds[:] = cm
    ds.endaccess()
    h5 = ((byte0.shape[0] + 4) // 5, (byte0.shape[1] + 4) // 5)
    for name, val in (("Latitude", 10.0 + np.arange(h5[0])[:, None] * 0.05 + np.zeros(h5)),
                      ("Longitude", 20.0 + np.zeros(h5) + np.arange(h5[1])[None, :] * 0.05)):
        ds = sd.create(name, SDC.FLOAT32, h5)
        ds[:] = val.astype(np.float32)
        ds.endaccess()
    sd.end()


def test_mod35_bit_patterns_to_exact_classes(tmp_path, capsys):
    pytest.importorskip("pyhdf")
    g1, g2 = tmp_path / "MOD35_L2.A2020001.0005.hdf", tmp_path / "MOD35_L2.A2020001.0010.hdf"
    # 49 clear -> clear; 45 (0.92) -> clear; 44 (0.898) -> mid; 25 (0.51) -> mid; 24 (0.49) -> cloud; 0 -> cloud
    _mod35_granule(g1, [[49, 45, 44], [25, 24, 0]])
    _mod35_granule(g2, [[-1, 49, 0]])
    assert main(["scenes", "import", "--format", "mod35", str(g1), str(g2), "--out", str(tmp_path / "out")]) == 0
    path = capsys.readouterr().out.split()[0]
    s = load_scene(path)
    assert s.scenario == "cloud" and s.classes.shape == (3, 201)
    lo = (201 - 3) // 2
    np.testing.assert_array_equal(s.classes[:, lo: lo + 3], [[2, 2, 1], [1, 0, 0], [255, 2, 0]])
    assert (s.classes[:, :lo] == 255).all() and (s.classes[:, lo + 3:] == 255).all()
    assert s.meta["source"].startswith("mod35:") and s.meta["lat"].shape == (3,)
    np.testing.assert_allclose(s.meta["lat"][:2], [10.0, 10.1], rtol=1e-6)  # the 5 km rows (3 // 5, 10 // 5) under the centres of 7 km rows 0, 1
    assert main(["scenes", "import", "--format", "mod35", str(g1), "--out", str(tmp_path / "o2"), "--clear-high", "0.95"]) == 0
    s2 = load_scene(capsys.readouterr().out.split()[0])
    assert s2.classes[0, lo + 1] == 1  # 45 / 49 = 0.918 < 0.95


# ---------------------------------------------------------------- GPM DPR
def _dpr_granule(path: Path, type_precip: np.ndarray, anvil: np.ndarray) -> None:
    import h5py

    with h5py.File(path, "w") as h:
        h["FS/CSF/typePrecip"] = type_precip.astype(np.int32)
        h["FS/CSF/flagAnvil"] = anvil.astype(np.int8)
        n = type_precip.shape
        h["FS/Latitude"] = (np.arange(n[0])[:, None] * 0.05 + np.zeros(n)).astype(np.float32)
        h["FS/Longitude"] = (np.arange(n[1])[None, :] * 0.05 + np.zeros(n)).astype(np.float32)


def test_dpr_types_to_exact_classes(tmp_path, capsys):
    pytest.importorskip("h5py")
    from dtlab.envs.importers import dpr_classes

    tp = np.array([[20_000_000, 10_000_000, 30_000_000, -1111, -9999, 21_000_123]])
    anvil = np.array([[0, 0, 0, 1, 0, 0]])
    np.testing.assert_array_equal(dpr_classes(tp, anvil), [[2, 1, 1, 1, 255, 2]])
    np.testing.assert_array_equal(dpr_classes(tp, None), [[2, 1, 1, 0, 255, 2]])
    # 7 scans x 49 rays of 5 km -> 5 rows x 35 columns of 7 km; every ray of scan k has one type
    types = np.array([20_000_000, -1111, 10_000_000, -9999, 20_000_000, -1111, 30_000_000])
    g = tmp_path / "2A.GPM.DPR.V9-test.HDF5"
    _dpr_granule(g, np.repeat(types[:, None], 49, axis=1), np.zeros((7, 49)))
    assert main(["scenes", "import", "--format", "gpm-dpr", str(g), "--out", str(tmp_path / "out")]) == 0
    s = load_scene(capsys.readouterr().out.split()[0])
    assert s.scenario == "storm" and s.classes.shape == (5, 201)
    rows = np.rint(np.arange(5) * 1.4).astype(int)  # nearest scans to 0, 7, 14, 21, 28 km: 0, 1, 3, 4, 6
    np.testing.assert_array_equal(s.classes[:, 100], dpr_classes(types[rows]))
    assert (s.classes[:, :83] == 255).all() and (s.classes[:, 118:] == 255).all() and (s.classes[0, 83:118] == 2).all()
    # a --name is a scene name, never a path: the file lands inside --out
    for name in ("a/b/../../x", "/tmp/abs", "..", ".hidden"):
        out = tmp_path / "named"
        assert main(["scenes", "import", "--format", "gpm-dpr", str(g), "--out", str(out), "--name", name]) == 0
        written = Path(capsys.readouterr().out.split()[0]).resolve()
        assert written.parent == out.resolve() and not written.name.startswith("."), (name, written)


# ---------------------------------------------------------------- the orbit and IMERG
def test_default_orbit():
    pytest.importorskip("sgp4")
    from dtlab.envs.orbit import default_satellite, nadir_track, period_minutes

    t0 = datetime(2000, 6, 1, tzinfo=timezone.utc)
    sat = default_satellite(t0)
    assert period_minutes(sat) == pytest.approx(98.8, abs=0.2)
    lat, lon = nadir_track(sat, t0, 6000)  # a full revolution
    assert lat.max() == pytest.approx(81.8, abs=0.2) and lat.min() == pytest.approx(-81.8, abs=0.2)
    step_km = np.degrees(np.arccos(np.clip(np.sin(np.radians(lat[:-1])) * np.sin(np.radians(lat[1:])) + np.cos(
        np.radians(lat[:-1])) * np.cos(np.radians(lat[1:])) * np.cos(np.radians(lon[1:] - lon[:-1])), -1, 1)))
    assert np.radians(step_km).mean() * 6371 == pytest.approx(6.8, abs=0.3)  # about one 7 km pixel per second


def test_imerg_along_the_track(tmp_path, capsys):
    pytest.importorskip("h5py")
    pytest.importorskip("sgp4")
    import h5py

    from dtlab.envs.orbit import default_satellite, nadir_track

    t0 = datetime(2000, 6, 1, tzinfo=timezone.utc)
    lat, lon = nadir_track(default_satellite(t0), t0, 100)
    glat = np.round(np.arange(lat.min() - 3, lat.max() + 3, 0.1), 2)  # a 0.1 degree grid under the first 100 s
    glon = np.round(np.arange(lon.min() - 3, lon.max() + 3, 0.1), 2)
    rate = np.full((1, glon.size, glat.size), 20.0, dtype=np.float32)  # a convective core everywhere ...
    rate[0, :, glat > lat[50]] = 1.0  # ... an anvil north of the 50th step ...
    rate[0, :, np.abs(glat - lat[70]) < 0.05] = -9999.9  # ... and a row of fill values
    g = tmp_path / "3B-HHR.MS.MRG.3IMERG.test.HDF5"
    with h5py.File(g, "w") as h:
        h["Grid/precipitation"] = rate
        h["Grid/lat"], h["Grid/lon"] = glat.astype(np.float32), glon.astype(np.float32)
        h["Grid/time"] = np.array([int(t0.timestamp())], dtype=np.int32)
    assert main(["scenes", "import", "--format", "imerg", str(g), "--out", str(tmp_path / "o"), "--seconds", "250"]) == 0
    s = load_scene(capsys.readouterr().out.split()[0])
    assert s.classes.shape == (250, 201) and s.scenario == "storm"
    assert (s.classes[:45, 100] == 2).all() and (s.classes[55:65, 100] == 1).all()
    assert s.classes[70, 100] == 255 and (s.classes[200:, 100] == 255).all()  # fill; off the grid (3 degrees = 49 s on)
    np.testing.assert_allclose(s.meta["lat"][:100], lat, atol=1e-9)


# ---------------------------------------------------------------- the real granules and bad files
@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/data/gpm (the real cut granules) is not here")
def test_real_granules_import(tmp_path, capsys):
    assert main(["scenes", "import", "--format", "gpm-dpr", str(DPR_REAL), "--out", str(tmp_path)]) == 0
    s = load_scene(capsys.readouterr().out.split()[0])
    assert s.classes.shape == (7, 201) and set(np.unique(s.classes)) <= {0, 1, 2, 255} and (s.classes != 255).any()
    assert s.meta["lat"][0] == pytest.approx(-66.0, abs=0.5)
    assert main(["scenes", "import", "--format", "imerg", str(IMERG_REAL), "--out", str(tmp_path), "--seconds", "60"]) == 0
    s = load_scene(capsys.readouterr().out.split()[0])
    assert s.classes.shape == (60, 201)  # the cut 1 x 1 degree grid lies off the default track: no data


def test_wrong_format_and_damaged_files(tmp_path, capsys):
    pytest.importorskip("h5py")
    pytest.importorskip("pyhdf")
    text = tmp_path / "notes.hdf"
    text.write_text("not a product file")
    for fmt, expect in (("mod35", "not a readable HDF4 file"), ("gpm-dpr", "not a readable HDF5 file"),
                        ("imerg", "not a readable HDF5 file")):
        assert main(["scenes", "import", "--format", fmt, str(text), "--out", str(tmp_path / "o")]) == 2
        assert expect in _err(capsys)
    import h5py

    other = tmp_path / "other.HDF5"
    with h5py.File(other, "w") as h:
        h["Grid/whatever"] = np.zeros(3)
    assert main(["scenes", "import", "--format", "gpm-dpr", str(other), "--out", str(tmp_path / "o")]) == 2
    assert "expected a GPM 2A-DPR granule" in _err(capsys)
    assert main(["scenes", "import", "--format", "imerg", str(other), "--out", str(tmp_path / "o")]) == 2
    assert "expected an IMERG 3B-HHR file" in _err(capsys)
    g = tmp_path / "dpr.HDF5"
    _dpr_granule(g, np.full((7, 49), -1111), np.zeros((7, 49)))
    cut = tmp_path / "cut.HDF5"
    cut.write_bytes(g.read_bytes()[:1500])
    assert main(["scenes", "import", "--format", "gpm-dpr", str(cut), "--out", str(tmp_path / "o")]) == 2
    assert str(cut) in _err(capsys)
    assert main(["scenes", "import", "--format", "mod35", str(tmp_path / "absent.hdf"), "--out", str(tmp_path)]) == 2
    assert "no such" in _err(capsys)


# ---------------------------------------------------------------- render and reproduce on scene files
def test_render_and_reproduce_on_scene_files(tmp_path, capsys):
    from dtlab.envs.scene import save_scene
    from dtlab.envs.synthetic import generate_scene

    folder = tmp_path / "scenes"
    for seed in (3, 4):
        save_scene(generate_scene("storm", T=2500, seed=seed), folder / f"storm-{seed}.npz")
    png = tmp_path / "strip.png"
    assert main(["render", "--scene", str(folder / "storm-3.npz"), "--method", "greedy_window", "--steps", "400",
                 "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["render", "--scene", str(folder / "storm-3.npz"), "--out", str(tmp_path / "x.jpg")]) == 2
    assert ".png" in _err(capsys)
    out = tmp_path / "run"
    assert main(["reproduce", "--quick", "--scenes", str(folder), "--methods", "dp,greedy_window", "--no-tuned",
                 "--no-progress", "--out", str(out)]) == 0
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * 2 and all(",storm-" in r for r in rows[1:]) and all(",test," in r for r in rows[1:])
    assert "storm" in (out / "table3.md").read_text() and "cloud" not in (out / "table3.md").read_text()


def test_tle_orbit_and_bad_tle(tmp_path, capsys):
    pytest.importorskip("sgp4")
    from dtlab.envs.orbit import OrbitError, nadir_track, tle_satellite

    # the ISS element set printed as the example of the TLE format (inclination 51.64 degrees)
    l1 = "1 25544U 98067A   08264.51782528 -.00002182  00000-0 -11606-4 0  2927"
    l2 = "2 25544  51.6416 247.4627 0006703 130.5360 325.0288 15.72125391563537"
    lat, _ = nadir_track(tle_satellite(l1, l2), datetime(2008, 9, 20, 12, 0, tzinfo=timezone.utc), 5600)
    assert lat.max() == pytest.approx(51.6, abs=0.3)
    with pytest.raises(OrbitError):
        tle_satellite("1 garbage", "2 garbage")
    bad = tmp_path / "bad.tle"
    bad.write_text("ISS\nnot a tle\n")
    assert main(["scenes", "import", "--format", "imerg", str(bad), "--tle-file", str(bad), "--out", str(tmp_path)]) == 2
    assert "two-line element set" in _err(capsys)


# ---------------------------------------------------------------- hostile product files
def _hostile_dpr(path: Path, case: str) -> None:
    """A 2A-DPR granule damaged in one way (``case``), written by h5py."""
    import h5py

    n = (7, 49)
    lat = (np.arange(n[0])[:, None] * 0.05 + np.zeros(n)).astype(np.float32)
    with h5py.File(path, "w") as h:
        tp = np.full(n, 20_000_000, dtype=np.int32)
        if case == "empty":
            h.create_dataset("FS/CSF/typePrecip", shape=(0, 49), dtype=np.int32)
        elif case == "group":
            h.create_group("FS/CSF/typePrecip")
        elif case == "compound":
            h["FS/CSF/typePrecip"] = np.zeros(n, dtype=[("a", "i4"), ("b", "f4")])
        elif case == "strings":
            h["FS/CSF/typePrecip"] = np.full(n, b"x", dtype="S3")
        elif case == "complex":
            h["FS/CSF/typePrecip"] = np.zeros(n, dtype=np.complex64)
        elif case == "uint64_max":
            h["FS/CSF/typePrecip"] = np.full(n, np.iinfo(np.uint64).max, dtype=np.uint64)
        elif case == "link_loop":
            h["FS/CSF/typePrecip"] = h5py.SoftLink("/FS/CSF/loop")
            h["FS/CSF/loop"] = h5py.SoftLink("/FS/CSF/typePrecip")
        elif case == "sparse_huge":  # declares 10^8 scans (19 GB) in a file of a few KB
            h.create_dataset("FS/CSF/typePrecip", shape=(10**8, 49), dtype=np.int32, chunks=(1000, 49))
        elif case == "virtual":  # a virtual dataset whose source is another file
            src = path.with_name("source.h5")
            with h5py.File(src, "w") as f:
                f["d"] = tp
            layout = h5py.VirtualLayout(shape=n, dtype=np.int32)
            layout[:] = h5py.VirtualSource(str(src), "d", shape=n)
            h.require_group("FS/CSF").create_virtual_dataset("typePrecip", layout)
        elif case == "external":
            raw = path.with_suffix(".raw")
            raw.write_bytes(tp.tobytes())
            h.create_dataset("FS/CSF/typePrecip", shape=n, dtype=np.int32, external=[(str(raw), 0, tp.nbytes)])
        else:
            h["FS/CSF/typePrecip"] = tp
        if case == "nan_lat":
            lat[2, 3] = np.nan
        h["FS/Latitude"] = lat[:, :40] if case == "mismatch" else lat
        h["FS/Longitude"] = lat


@pytest.mark.parametrize("case,expect", [
    ("empty", "FS/CSF/typePrecip is empty"), ("group", "FS/CSF/typePrecip is a group, expected a dataset"),
    ("compound", "expected integers"), ("strings", "expected integers"), ("complex", "expected integers"),
    ("uint64_max", "outside the int32 range"), ("link_loop", "its link cannot be followed"),
    ("sparse_huge", "over the 2,048 MiB read cap"), ("external", "stored outside the file (external)"),
    ("virtual", "stored outside the file (virtual)"),
    ("nan_lat", "FS/Latitude holds NaN"), ("mismatch", "must be the same (scan, ray) grid"),
])
def test_hostile_dpr_granules_fail_in_one_line_and_write_nothing(tmp_path, capsys, case, expect):
    pytest.importorskip("h5py")
    g = tmp_path / f"2A.GPM.DPR.{case}.HDF5"
    _hostile_dpr(g, case)
    out = tmp_path / "out"
    assert main(["scenes", "import", "--format", "gpm-dpr", str(g), "--out", str(out)]) == 2
    err = _err(capsys)
    assert expect in err and str(g) in err, err
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("case,args,expect", [
    ("empty_lat", [], "Grid/lat is empty"), ("time_far", [], "outside 1970..2100"),
    ("ok", ["--start", "9999-01-01T00:00:00"], "outside 1970..2099"), ("ok", ["--seconds", "1000000000000"], "over the cap"),
    ("descending", [], "Grid/lat must increase"), ("nan_rate", [], None),
])
def test_hostile_imerg_files(tmp_path, capsys, case, args, expect):
    pytest.importorskip("h5py")
    pytest.importorskip("sgp4")
    import h5py

    glat, glon = np.round(np.arange(-10, 10, 0.1), 2), np.round(np.arange(-10, 10, 0.1), 2)
    rate = np.full((1, glon.size, glat.size), 2.0, dtype=np.float32)
    if case == "nan_rate":
        rate[0, :5] = np.nan  # IMERG's own missing values: no data, not an error
    g = tmp_path / f"3B-HHR.{case}.HDF5"
    with h5py.File(g, "w") as h:
        h["Grid/precipitation"] = rate
        h["Grid/lat"] = (np.zeros(0) if case == "empty_lat" else glat[::-1] if case == "descending" else glat).astype(np.float32)
        h["Grid/lon"] = glon.astype(np.float32)
        h["Grid/time"] = np.array([10**12 if case == "time_far" else 959817600], dtype=np.int64 if case == "time_far" else np.int32)
    out = tmp_path / "out"
    code = main(["scenes", "import", "--format", "imerg", str(g), "--out", str(out), "--seconds", "60", *args])
    if expect is None:
        assert code == 0
        s = load_scene(capsys.readouterr().out.split()[0])
        assert s.classes.shape == (60, 201)
        return
    assert code == 2
    assert expect in _err(capsys)
    assert not out.exists() or not any(out.iterdir())
