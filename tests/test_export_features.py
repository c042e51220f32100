"""The numpy-only reference feature extractor of exports (algos/export_features.py) against dtlab.

Every output must be *bit-identical* (``np.array_equal``, float32) to what dtlab's world, tables
and transforms give on synthetic days: the 13 ``features`` (the world's observation), the 18 rich
ones (``features`` + :func:`dtlab.envs.features.pool_rich_table`, what ``RichFeatures`` appends),
the Q-state, the pooled image (:func:`dtlab.algos.nets.pool_lookahead`) and the rewards MPC plans
over (``tables.best_reward('disk')``, ``-1`` where nothing is reachable or past the day's end).
The extractor is loaded from a copy outside the package, as an export folder holds it.
"""

from __future__ import annotations

import ast
import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from dtlab.algos.nets import pool_lookahead
from dtlab.envs.features import pool_rich_table, pool_steps, rich_features
from dtlab.envs.geometry import Geometry
from dtlab.envs.make import make_world
from dtlab.envs.pool import build_pool
from dtlab.envs.scene import Scene
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables
from dtlab.envs.variants.base import BaseWorld

SOURCE = Path(__file__).resolve().parents[1] / "algos" / "export_features.py"
OBS = ("lookahead", "features", "qstate", "soc_level", "t")


@pytest.fixture(scope="module")
def fe(tmp_path_factory):
    """The extractor module, imported from a copy in a folder of its own (as ``features.py``)."""
    path = tmp_path_factory.mktemp("export") / "features.py"
    shutil.copy(SOURCE, path)
    spec = importlib.util.spec_from_file_location("export_features_copy", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(params=[False, True], ids=["numpy", "compiled"])
def compiled(request):
    """Each world-truth test runs the numpy reference and the compiled step (numba)."""
    return request.param


def _holes(scene: Scene, seed: int, p: float, gaps=()) -> Scene:
    """``scene`` with no data: scattered pixels (share ``p``), rectangles, and whole-row ``gaps``."""
    rng = np.random.default_rng(seed)
    c = scene.classes.copy()
    c[rng.random(c.shape) < p] = 255
    T, W = c.shape
    for _ in range(6):
        t0, j0 = int(rng.integers(0, T)), int(rng.integers(0, W))
        c[t0: t0 + int(rng.integers(5, 60)), j0: j0 + int(rng.integers(5, 80))] = 255
    for a, b in gaps:
        c[a:b] = 255
    return Scene(c, scene.scenario, name=f"{scene.name}-holes")


def _eq(got, want, what: str, d: int, t: int) -> None:
    if not np.array_equal(got, want):
        raise AssertionError(f"{what} differs on day {d} at t = {t}:\n  extractor {got!r}\n  dtlab     {want!r}")


def _play(fe, world, policy, rng, unknown_end=(), compiled=False) -> dict:
    """Step the eval ``world`` (all days at once) with ``policy(d, t, rng)`` and check every output
    of one extractor per day at every observation (terminal one included). Days in ``unknown_end``
    also get an extractor without ``day_steps``, checked where it must agree. Returns coverage stats."""
    pool = world.pool
    S, D = pool.stride, pool.n_days
    rich = pool_rich_table(pool)
    n = pool.max_len + 200
    ahead = np.full((D, n), -1, dtype=np.int64)
    for d, tb in enumerate(pool.tables):
        bc = tb.best_class["disk"]
        ahead[d, : tb.T] = np.where(bc >= 0, tb.best_reward("disk"), -1)
    H = fe.FeatureExtractor().max_ahead
    exs = [fe.FeatureExtractor(compiled=compiled) for _ in range(D)]
    for ex, L in zip(exs, pool.lengths):
        ex.reset(day_steps=int(L))
    blind = {d: fe.FeatureExtractor(compiled=compiled) for d in unknown_end}
    stats = {"steps": 0, "socs": set(), "unreachable": 0, "past_end": 0}
    obs = world.reset()
    for _ in range(world.max_steps + 1):
        pooled = pool_lookahead(torch.from_numpy(obs["lookahead"]), (8, 8)).numpy()
        for d in range(D):
            t, soc, L = int(obs["t"][d]), int(obs["soc_level"][d]), int(pool.lengths[d])
            ex = exs[d]
            ex.step(obs["lookahead"][d])
            assert ex.t == t
            f = ex.features(soc)
            assert f.dtype == np.float32 and f.shape == (13,)
            _eq(f, obs["features"][d], "features", d, t)
            fr = ex.features(soc, "rich")
            assert fr.dtype == np.float32 and fr.shape == (18,)
            _eq(fr, np.concatenate([obs["features"][d], rich[d * S + t]]), "rich features", d, t)
            q = ex.qstate(soc)
            assert isinstance(q, int)
            _eq(q, obs["qstate"][d], "qstate", d, t)
            p = ex.pooled((8, 8))
            assert p.dtype == np.uint8
            _eq(p, pooled[d], "pooled image", d, t)
            r = ex.rewards_ahead(H)
            assert r.dtype == np.int64 and r.shape == (H,)
            _eq(r, ahead[d, t: t + H], "rewards_ahead(74)", d, t)
            _eq(ex.rewards_ahead(73), ahead[d, t: t + 73], "rewards_ahead(73)", d, t)
            if d in blind and t < L:  # day end unknown: agrees wherever nothing past the end is looked at
                b = blind[d]
                b.step(obs["lookahead"][d])
                _eq(b.features(soc), obs["features"][d], "features (no day_steps)", d, t)
                _eq(b.qstate(soc), obs["qstate"][d], "qstate (no day_steps)", d, t)
                _eq(b.pooled(), pooled[d], "pooled (no day_steps)", d, t)
                _eq(b.rewards_ahead(H)[: L - t], ahead[d, t: min(t + H, L)], "rewards_ahead (no day_steps)", d, t)
                if t + H + 27 <= L:
                    _eq(b.features(soc, "rich"), fr, "rich features (no day_steps)", d, t)
            stats["steps"] += 1
            stats["socs"].add(soc)
            stats["unreachable"] += int(t < L and ahead[d, t] < 0)
            stats["past_end"] += int(t >= L)
        if bool(world.done_rows().all()):
            break
        act = np.array([policy(d, int(obs["t"][d]), rng) for d in range(D)], dtype=np.int64)
        obs = world.step(act)
    return stats


def _policy(d: int, t: int, rng) -> int:
    """Day 0: sample whenever allowed; day 1: at random; day 2: every 6th step."""
    if d % 3 == 0:
        return 1
    if d % 3 == 1:
        return int(rng.random() < 0.3)
    return int(t % 6 == 0)


# ----------------------------------------------------------------------------------------------
def test_imports_only_numpy_and_stdlib():
    """numpy and the standard library at import; numba only inside ``_kernels`` (``compiled=True``)."""
    tree = ast.parse(SOURCE.read_text())
    allowed = set(sys.stdlib_module_names) | {"numpy"}
    kernels = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "_kernels")
    lazy = {a.name for n in ast.walk(kernels) if isinstance(n, ast.Import) for a in n.names}
    assert lazy == {"numba"}, lazy
    inside = {id(n) for n in ast.walk(kernels)}
    found = set()
    for node in ast.walk(tree):
        if id(node) in inside:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "no relative imports: the file must work on its own"
            found.add(node.module.split(".")[0])
        elif isinstance(node, ast.Name) and node.id == "__import__":
            raise AssertionError("no dynamic imports")
    assert found - allowed == set(), f"imports beyond numpy and the standard library: {found - allowed}"
    assert "numpy" in found and not found & {"importlib", "dtlab", "numba", "torch", "scipy"}


def _run_alone(tmp_path, code: str) -> None:
    """Run ``code`` in a fresh interpreter beside a lone copy of the extractor (``features.py``); it must exit 0."""
    shutil.copy(SOURCE, tmp_path / "features.py")
    res = subprocess.run([sys.executable, "-I", "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr


def test_runs_alone(tmp_path):
    """Imported in a fresh interpreter from a lone copy it pulls in nothing but numpy (and works)."""
    code = ("import sys, numpy as np\n"
            "sys.path.insert(0, '.')\n"
            "import features\n"
            "ex = features.FeatureExtractor({'geometry': {'lookahead_radius': 100, 'primary_radius': 27, 'width': 201},"
            " 'battery': {'capacity': 100}, 'method': 'bc'})\n"
            "ex.reset(); ex.step(np.zeros((101, 201), np.uint8)); x = ex.features(100, 'rich')\n"
            "assert x[0] == 1.0 and x[1] == 1.0 and x[10] == 1.0 and 0.5 < x[7] < 0.52 and x[13] == np.float32(1 / 73), x\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('dtlab', 'numba', 'torch', 'scipy', 'envs', 'algos'))\n"
            "assert not bad, bad\n")
    _run_alone(tmp_path, code)


def test_compiled_needs_numba_and_says_so(tmp_path):
    """Without numba, compiled=True is a one-line ValueError; the numpy reference still works."""
    code = ("import sys, numpy as np\n"
            "sys.modules['numba'] = None\n"  # import numba fails
            "sys.path.insert(0, '.')\n"
            "import features\n"
            "try:\n"
            "    features.FeatureExtractor(None, compiled=True)\n"
            "except ValueError as exc:\n"
            "    assert 'needs numba' in str(exc), exc\n"
            "else:\n"
            "    raise AssertionError('compiled=True without numba did not raise')\n"
            "ex = features.FeatureExtractor(None)\n"
            "ex.step(np.zeros((101, 201), np.uint8)); assert ex.qstate(100) == 100 * 64 + 9\n")
    _run_alone(tmp_path, code)


def test_cloud_days_bit_identical(fe, compiled):
    """Cloud: a full-width day, a short narrow day off the track's centre (off-swath columns, the
    day's both edges in one view, 500+ steps past its end in the eval batch) and a day full of no
    data with a gap wider than the primary disk."""
    full = generate_scene("cloud", T=600, seed=11)
    short = generate_scene("cloud", T=90, W=120, seed=12)
    holes = _holes(generate_scene("cloud", T=420, seed=13), seed=1, p=0.3, gaps=[(150, 240), (300, 305)])
    days = [full, (short, compute_tables(short, track_col=30)), holes]
    world = make_world("cloud", mode="eval", days=days, observations=OBS)
    st = _play(fe, world, _policy, np.random.default_rng(0), unknown_end=(0, 2), compiled=compiled)
    assert st["steps"] == 3 * 601
    assert len(st["socs"]) > 50  # SOC varies (from 100 down to the sampling floor)
    assert st["unreachable"] > 30 and st["past_end"] > 500


def test_storm_days_bit_identical(fe, compiled):
    """Storm (rare high class): a plain day and a narrow day with half its pixels missing."""
    plain = generate_scene("storm", T=500, seed=25)
    holes = _holes(generate_scene("storm", T=260, W=150, seed=22), seed=2, p=0.5, gaps=[(0, 40), (200, 260)])
    world = make_world("storm", mode="eval", days=[plain, holes], observations=OBS)
    st = _play(fe, world, _policy, np.random.default_rng(1), unknown_end=(0,), compiled=compiled)
    assert st["steps"] == 2 * 501 and len(st["socs"]) > 30 and st["unreachable"] > 30
    tb = world.pool.tables[0]
    assert (tb.best_class["disk"] == 2).any() and (tb.best_class["disk"] == 1).any()


def test_pooled_other_blocks(fe, compiled):
    """Other pooling blocks, against ``pool_lookahead`` of the world's image and ``pool_steps``."""
    scene = _holes(generate_scene("cloud", T=160, seed=31), seed=3, p=0.2)
    world = make_world("cloud", mode="eval", days=[scene], observations=OBS)
    pool = world.pool
    rows = pool.image_rows()
    ex = fe.FeatureExtractor(compiled=compiled)
    ex.reset(day_steps=scene.T)
    obs = world.reset()
    blocks = [(8, 8), (4, 16), (1, 1), (16, 15), (101, 2), (7, 9)]
    for t in range(scene.T + 1):
        ex.step(obs["lookahead"][0])
        if t % 9 == 0 or t >= scene.T - 2:
            img = torch.from_numpy(obs["lookahead"][0])
            for blk in blocks:
                got = ex.pooled(blk)
                _eq(got, pool_lookahead(img, blk).numpy(), f"pooled {blk}", 0, t)
                _eq(got, pool_steps(rows, np.array([t]), pool.geometry.lookahead_radius, blk)[0], f"pool_steps {blk}", 0, t)
        obs = world.step(np.zeros(1, dtype=np.int64))
    with pytest.raises(ValueError, match="255"):
        ex.pooled((16, 16))


def test_pass_from_mid_day(fe, compiled):
    """A train-mode pass that starts in the middle of a day: seeded with the nadir rows of the steps
    before, the extractor agrees from its first step; without them, only once ``R_P`` steps passed."""
    scene = generate_scene("cloud", T=500, seed=41)
    world = make_world("cloud", mode="train", days=[scene], horizon=120, seed=0, observations=OBS)
    pool = world.pool
    start, end = 300, 420
    world.start_row(0, 0, start, end, 37)
    obs = world.observe()
    past = pool.image_rows()[start - 40: start]  # the ground rows of steps start-40 .. start-1 (row 0 of their images)
    ex, fresh = fe.FeatureExtractor(compiled=compiled), fe.FeatureExtractor(compiled=compiled)
    ex.reset(day_steps=scene.T - start, past_rows=past)
    fresh.reset(day_steps=scene.T - start)
    rich = rich_features(pool.tables[0])
    best = np.where(pool.tables[0].best_class["disk"] >= 0, pool.tables[0].best_reward("disk"), -1)
    rng = np.random.default_rng(2)
    differed = 0
    for k in range(end - start):
        t, soc = int(obs["t"][0]), int(obs["soc_level"][0])
        assert t == start + k
        ex.step(obs["lookahead"][0])
        fresh.step(obs["lookahead"][0])
        _eq(ex.features(soc), obs["features"][0], "features", 0, t)
        _eq(ex.features(soc, "rich"), np.concatenate([obs["features"][0], rich[t]]), "rich features", 0, t)
        _eq(ex.qstate(soc), obs["qstate"][0], "qstate", 0, t)
        _eq(ex.rewards_ahead(73), best[t: t + 73], "rewards_ahead", 0, t)
        if k >= 27:
            _eq(fresh.features(soc), obs["features"][0], "features (no past rows)", 0, t)
        else:
            differed += not np.array_equal(fresh.features(soc), obs["features"][0])
        obs = world.step(np.array([int(rng.random() < 0.3)]))
    assert differed == 27  # the rows behind nadir matter


def test_rows_past_the_day_end_are_no_data(fe, compiled):
    """A sensor that sees on past the day's last row (a day cut from a longer track): with
    ``day_steps`` the extractor still gives what dtlab gives for the day as cut."""
    track = generate_scene("cloud", T=330, seed=61)
    day = track.window(0, 230)
    seen = make_world("cloud", mode="eval", days=[track], observations=OBS)  # the images the sensor takes
    truth = make_world("cloud", mode="eval", days=[day], observations=OBS)
    rich = pool_rich_table(truth.pool)
    tb = truth.pool.tables[0]
    best = np.full(400, -1, dtype=np.int64)
    best[: day.T] = np.where(tb.best_class["disk"] >= 0, tb.best_reward("disk"), -1)
    ex = fe.FeatureExtractor(compiled=compiled)
    ex.reset(day_steps=day.T)
    o_seen, o = seen.reset(), truth.reset()
    for t in range(day.T + 1):
        soc = int(o["soc_level"][0])
        ex.step(o_seen["lookahead"][0])
        _eq(ex.features(soc), o["features"][0], "features", 0, t)
        _eq(ex.features(soc, "rich"), np.concatenate([o["features"][0], rich[t]]), "rich features", 0, t)
        _eq(ex.qstate(soc), o["qstate"][0], "qstate", 0, t)
        _eq(ex.pooled(), pool_lookahead(torch.from_numpy(o["lookahead"][0]), (8, 8)).numpy(), "pooled", 0, t)
        _eq(ex.rewards_ahead(74), best[t: t + 74], "rewards_ahead", 0, t)
        a = np.array([t % 4 == 0], dtype=np.int64)
        o_seen, o = seen.step(a), truth.step(a)


def test_other_geometry(fe, compiled):
    """Smaller radii (R_P = 10, R_L = 40) and other rewards, through the world over such a pool."""
    g = Geometry(primary_radius=10, lookahead_radius=40)
    scenes = [generate_scene("storm", T=300, W=90, seed=51), _holes(generate_scene("storm", T=200, W=60, seed=52), 5, 0.3)]
    days = [(s, compute_tables(s, g, rewards=(2, 7, 50))) for s in scenes]
    pool = build_pool(days, "disk", g)
    world = BaseWorld(pool, None, mode="eval", observations=OBS)
    spec = {"geometry": {"lookahead_radius": 40, "primary_radius": 10, "width": 81}, "rewards": [2, 7, 50]}
    exs = [fe.FeatureExtractor(spec, compiled=compiled) for _ in scenes]
    assert exs[0].primary_size == g.primary_size and exs[0].lookahead_size == g.lookahead_size
    assert exs[0].max_ahead == 31
    for ex, s in zip(exs, scenes):
        ex.reset(day_steps=s.T)
    ahead = np.full((2, 600), -1, dtype=np.int64)
    for d, (_, tb) in enumerate(days):
        ahead[d, : tb.T] = np.where(tb.best_class["disk"] >= 0, tb.best_reward("disk"), -1)
    obs = world.reset()
    for _ in range(world.max_steps + 1):
        for d, ex in enumerate(exs):
            t, soc = int(obs["t"][d]), int(obs["soc_level"][d])
            ex.step(obs["lookahead"][d])
            _eq(ex.features(soc), obs["features"][d], "features", d, t)
            _eq(ex.qstate(soc), obs["qstate"][d], "qstate", d, t)
            _eq(ex.rewards_ahead(31), ahead[d, t: t + 31], "rewards_ahead", d, t)
            _eq(ex.pooled((8, 8)), pool_lookahead(torch.from_numpy(obs["lookahead"][d]), (8, 8)).numpy(), "pooled", d, t)
        if bool(world.done_rows().all()):
            break
        obs = world.step(np.array([int(obs["t"][0]) % 3 == 0, 1], dtype=np.int64))


def test_api_errors(fe):
    FE = fe.FeatureExtractor
    ex = FE()
    with pytest.raises(RuntimeError, match="step"):
        ex.features(50)
    with pytest.raises(ValueError, match="columns"):
        ex.step(np.zeros((101, 200), np.uint8))
    with pytest.raises(ValueError, match="shape"):
        ex.step(np.zeros((100, 201), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        ex.step(np.full((101, 201), 300))
    ex.step(np.zeros((101, 201), np.int64))  # integers 0..255 of another dtype are taken
    with pytest.raises(ValueError, match="soc"):
        ex.features(101)
    with pytest.raises(ValueError, match="soc"):
        ex.qstate(-1)
    with pytest.raises(ValueError, match="feature set"):
        ex.features(5, "wide")
    with pytest.raises(ValueError, match="H"):
        ex.rewards_ahead(75)
    for bad in ({"geometry": {"lookahead_radius": 100, "primary_radius": 27, "width": 200}},
                {"primary_radius": 30, "lookahead_radius": 20}, {"lookahead_radius": 128},
                {"rewards": (1, 10)}, {"battery": {"capacity": 0}}, {"rich_horizon": 74}):
        with pytest.raises(ValueError):
            FE(bad)
    half = FE({"capacity": 50})
    half.step(np.full((101, 201), 255, np.uint8))
    assert half.features(25)[0] == np.float32(0.5) and half.qstate(25) == 25 * 64
    assert (half.rewards_ahead(74) == -1).all() and not half.features(25)[1:].any()


def test_long_pass_then_reset_and_restart(fe, compiled):
    """A day far longer than the extractor's buffers (they wrap around twice), with a no-data run
    longer than the view, the pooled image checked late in the pass; then the same extractor reset
    twice: the day replayed from its start, and a pass that starts mid-day from the recorded nadir rows."""
    scene = _holes(generate_scene("storm", T=1400, seed=71), seed=7, p=0.1, gaps=[(500, 800)])
    world = make_world("storm", mode="eval", days=[scene], observations=OBS)
    rich = pool_rich_table(world.pool)
    tb = world.pool.tables[0]
    best = np.full(scene.T + 200, -1, dtype=np.int64)
    best[: tb.T] = np.where(tb.best_class["disk"] >= 0, tb.best_reward("disk"), -1)
    ex = fe.FeatureExtractor(compiled=compiled)
    ex.reset(day_steps=scene.T)
    frames, seen = [], []  # per step: the image; (SOC, features, Q-state)

    def check(t):
        soc, f, q = seen[t]
        _eq(ex.features(soc), f, "features", 0, t)
        _eq(ex.features(soc, "rich"), np.concatenate([f, rich[t]]), "rich features", 0, t)
        _eq(ex.qstate(soc), q, "qstate", 0, t)
        _eq(ex.rewards_ahead(74), best[t: t + 74], "rewards_ahead", 0, t)

    obs = world.reset()
    for _ in range(world.max_steps + 1):
        t = int(obs["t"][0])
        frames.append(obs["lookahead"][0].copy())
        seen.append((int(obs["soc_level"][0]), obs["features"][0].copy(), int(obs["qstate"][0])))
        ex.step(frames[t])
        check(t)
        if t >= 1000:
            _eq(ex.pooled((8, 8)), pool_lookahead(torch.from_numpy(frames[t]), (8, 8)).numpy(), "pooled", 0, t)
        if bool(world.done_rows().all()):
            break
        obs = world.step(np.array([t % 7 == 0], dtype=np.int64))
    assert len(frames) == scene.T + 1
    assert sum(not f[1:].any() for _, f, _ in seen[: scene.T]) > 100  # nothing at all in view for a while
    ex.reset(day_steps=scene.T)  # the day again, from its start
    for t in range(150):
        ex.step(frames[t])
        check(t)
    s0 = 450  # a pass from before the no-data run into it, the 30 nadir rows before it given
    ex.reset(day_steps=scene.T - s0, past_rows=np.stack([f[0] for f in frames[s0 - 30: s0]]))
    for k in range(300):
        ex.step(frames[s0 + k])
        assert ex.t == k
        check(s0 + k)


def test_compiled_step_reads_any_memory_layout(fe):
    """The compiled step's one-call path reads the new pixels by flat index (in address order):
    images in Fortran order and strided views of a wider array give what the numpy reference
    gives on the contiguous images, step by step."""
    scene = _holes(generate_scene("cloud", T=260, seed=5), seed=3, p=0.05)
    world = make_world("cloud", mode="eval", days=[scene], observations=OBS)
    ref, ex = fe.FeatureExtractor(), fe.FeatureExtractor(compiled=True)
    ref.reset(day_steps=scene.T)
    ex.reset(day_steps=scene.T)
    obs = world.reset()
    for t in range(scene.T):
        img = obs["lookahead"][0].copy()
        wide = np.full((img.shape[0], 2 * img.shape[1]), 7, dtype=np.uint8)
        wide[:, ::2] = img
        ref.step(img)
        ex.step(np.asfortranarray(img) if t % 2 else wide[:, ::2])
        soc = t % 101
        _eq(ex.qstate(soc), ref.qstate(soc), "qstate", 0, t)
        _eq(ex.features(soc, "rich"), ref.features(soc, "rich"), "rich features", 0, t)
        _eq(ex.rewards_ahead(74), ref.rewards_ahead(74), "rewards_ahead", 0, t)
        obs = world.step(np.array([0], dtype=np.int64))


def test_eclipse_timeline_inputs_bit_identical(fe, compiled):
    """The eclipse variant: ``PassTimeline`` over one orbit (what an export's ``timeline.npz``
    holds) gives, at every step of passes longer than the orbit, the world's extra features (after
    the 13, before the rich 5), its Q-state context and its recharge (the SOC the world reports
    next); a pass that starts later on the orbit reads it with an ``offset``."""
    from dtlab.envs import variants
    from dtlab.envs.battery import Battery

    ecl = variants.options("eclipse", eclipse_fraction=0.4, orbit_steps=150, eclipse_phase=40, eclipse_recharge=0)
    one = variants.of(ecl).periodic_timeline(Battery(), ecl)
    scenes = [generate_scene("cloud", T=400, seed=41), generate_scene("storm", T=330, W=150, seed=42)]
    for k, scene in enumerate(scenes):
        lag = 25 * k  # the second pass starts 25 steps later on the orbit
        opts = ecl.replace(eclipse_phase=ecl.eclipse_phase + lag)
        world = make_world(scene.scenario, mode="eval", days=[scene], observations=OBS, variant=opts)
        tl = fe.PassTimeline(one.recharge, one.context, one.extras, one.n_context, offset=lag)
        rich = pool_rich_table(world.pool)
        ex = fe.FeatureExtractor(compiled=compiled)
        ex.reset(day_steps=scene.T)
        rng = np.random.default_rng(k)
        obs, dark_steps = world.reset(), 0
        for t in range(scene.T):
            ex.step(obs["lookahead"][0])
            soc = int(obs["soc_level"][0])
            f = ex.features(soc, "default", tl.extras(t))
            assert f.shape == (15,)
            _eq(f, obs["features"][0], "eclipse features", k, t)
            _eq(ex.features(soc, "rich", tl.extras(t)), np.concatenate([obs["features"][0], rich[t]]), "eclipse rich", k, t)
            _eq(ex.qstate(soc, tl.context(t), tl.n_context), obs["qstate"][0], "eclipse qstate", k, t)
            a = int(rng.random() < 0.4)
            obs = world.step(np.array([a]))
            if t + 1 < scene.T:
                spent = 5 if a and soc >= 5 else 0
                assert int(obs["soc_level"][0]) == min(100, soc - spent + tl.recharge(t)), (k, t)
            dark_steps += int(tl.recharge(t) == 0)
        assert 0.3 * scene.T < dark_steps < 0.5 * scene.T  # both illuminations, several orbits
    np.testing.assert_array_equal(fe.PassTimeline.constant(1).recharge_ahead(5, 3), [1, 1, 1])


def test_compiled_footprints_of_any_shape(fe):
    """The compiled step keeps each footprint's class counts, one row in and one out per column;
    a footprint whose column is not one run of rows (here a pixel taken out of a cell's middle)
    reads whole footprints instead: both give the numpy reference's cell classes and features."""
    from dtlab.envs import variants

    slew = variants.options("slew", cell=9, rate=1, slew_cost=1)
    scene = _holes(generate_scene("storm", T=700, seed=9), 9, 0.05)
    world = make_world("storm", mode="eval", days=[scene], observations=OBS, variant=slew)
    arrays = dict(variants.of(slew).export_data(slew, world.pool.geometry)["arrays"])
    st, off = arrays["start"], np.asarray(arrays["offsets"])
    p = int(np.argmax(np.diff(st)))  # the largest footprint: drop a pixel from its middle
    mid = int(st[p]) + int(np.diff(st)[p]) // 2
    holed = dict(arrays, offsets=np.delete(off, mid, axis=0), start=np.where(np.arange(st.size) > p, st - 1, st))
    for arr, runs in ((arrays, True), (holed, False)):
        cells = fe.PointingCells(arr)
        ref, ex = fe.FeatureExtractor(None, cells), fe.FeatureExtractor(None, cells, compiled=True)
        assert (ex._cargs is not None) == runs
        for e in (ref, ex):
            e.reset(day_steps=scene.T)
        obs = world.reset()
        for t in range(scene.T):
            img = obs["lookahead"][0].copy()
            ref.step(img)
            ex.step(img)
            _eq(np.stack(ex.cell_classes()), np.stack(ref.cell_classes()), "cell classes", 0, t)
            c = t % cells.n_cells
            _eq(ex.features(t % 101, cell=c), ref.features(t % 101, cell=c), "slew features", 0, t)
            obs = world.step(np.array([0], dtype=np.int64))


@pytest.mark.parametrize("opts", [{"cell": 9, "rate": 1, "slew_cost": 1}, {"cell": 7, "rate": 2, "slew_cost": 3}])
def test_slew_cell_inputs_bit_identical(fe, opts, compiled):
    """The slew variant: with the pointing cells an export carries (``cells.npz``), the extractor
    gives the slew world's ``features`` (cell, scene, per-move class now and ahead), rich columns,
    ``cell_map``, Q-state and ``action_mask`` at every step, and ``next_cell`` follows the world's
    boresight, on days with holes and gaps, passes that end, one longer than the ground buffer,
    and random moves."""
    from dtlab.envs import variants
    from dtlab.envs.battery import Battery

    slew = variants.options("slew", **opts)
    b = Battery()
    obs_keys = ("lookahead", "features", "qstate", "action_mask", "cell_map", "cell_window", "cell", "soc_level", "t")
    scenes = [_holes(generate_scene("cloud", T=1100, seed=51), 51, 0.02, gaps=[(100, 130)]),  # long: the buffer compacts
              _holes(generate_scene("cloud", T=90, seed=52), 52, 0.3)]
    world = make_world("cloud", len(scenes), mode="eval", days=scenes, observations=obs_keys, variant=slew, battery=b)
    data = variants.of(slew).export_data(slew, world.pool.geometry)
    assert data["kind"] == "cells"
    cells = fe.PointingCells(data["arrays"])
    rich = pool_rich_table(world.pool)
    S = world.pool.stride
    exs = [fe.FeatureExtractor({"battery": b.__dict__}, cells, compiled=compiled) for _ in scenes]
    for ex, sc in zip(exs, scenes):
        ex.reset(day_steps=sc.T)
    cur = [cells.center] * len(scenes)
    rng = np.random.default_rng(5)
    obs, seen = world.reset(), {"moves": 0, "cls2_ahead": 0}
    for t in range(max(sc.T for sc in scenes)):
        act = np.zeros(len(scenes), dtype=np.int64)
        for d, sc in enumerate(scenes):
            if t >= sc.T:
                continue
            ex = exs[d]
            ex.step(obs["lookahead"][d])
            soc, p = int(obs["soc_level"][d]), int(obs["cell"][d])
            assert p == cur[d], (d, t)
            _eq(ex.features(soc, cell=p), obs["features"][d], "slew features", d, t)
            _eq(ex.features(soc, "rich", cell=p), np.concatenate([obs["features"][d], rich[d * S + t]]), "slew rich", d, t)
            now, ahead = ex.cell_classes()
            _eq(np.stack([now, ahead]), obs["cell_map"][d], "cell_map", d, t)
            _eq(ex.cell_window(), obs["cell_window"][d], "cell_window", d, t)
            onehot = np.eye(cells.n_cells, dtype=np.float32)[p]
            win = obs["cell_window"][d]
            _eq(ex.features(soc, "window", cell=p),
                np.concatenate([obs["features"][d], onehot, np.concatenate([win == 1, win == 2], axis=1).ravel()]).astype(np.float32),
                "slew window features", d, t)
            _eq(ex.qstate(soc, cell=p), obs["qstate"][d], "slew qstate", d, t)
            mask = ex.action_mask(soc, p)
            _eq(mask, obs["action_mask"][d], "slew action mask", d, t)
            a = int(rng.integers(0, 2 * cells.n_moves))  # masked or not: the rule reduces what it cannot pay
            act[d] = a
            cur[d] = ex.next_cell(p, a, soc)
            seen["moves"] += int(cur[d] != p)
            seen["cls2_ahead"] += int((ahead == 2).any())
        obs = world.step(act, active=t < np.array([sc.T for sc in scenes]))
    assert seen["moves"] > 50 and seen["cls2_ahead"] > 10


@pytest.mark.parametrize("form", [
    {"n_satellites": 2, "lags": (0, 40), "offsets": (0, 0), "revisit_value": 0.0, "crosslink": True},
    {"n_satellites": 3, "lags": (0, 7, 30), "offsets": (0, 11, -5), "revisit_value": 0.5, "crosslink": True},
    {"n_satellites": 3, "lags": (0, 1, 2), "offsets": (0, 0, 0), "revisit_value": 0.0, "crosslink": True},
    {"n_satellites": 2, "lags": (25, 0), "offsets": (3, 0), "revisit_value": 0.0, "crosslink": False},
])
def test_formation_observations_bit_identical(fe, form, compiled):
    """The constellation variant: one extractor and one ``Crosslink`` per satellite, fed its own
    lookahead images and the pixels the others' samples take (each satellite's ``take``, sent in
    index order), give every satellite's ``observation`` of the world at every active step, and
    ``take`` earns exactly the world's reward, under random actions on days with holes."""
    from dtlab.envs import variants

    c = variants.options("constellation", **form)
    scenes = [_holes(generate_scene("storm", T=300, seed=61), 61, 0.05), generate_scene("storm", T=160, seed=62)]
    world = make_world("storm", len(scenes), mode="eval", days=scenes, variant=c,
                       observations=("observation", "lookahead", "soc_level", "local_t", "action_mask"))
    spec = {"formation": {**variants.of(c).export_data(c, world.pool.geometry), "scene_width": scenes[0].W}}
    N, D = c.n_satellites, len(scenes)
    exs = [[fe.FeatureExtractor(compiled=compiled) for _ in range(N)] for _ in range(D)]
    cls = [[fe.Crosslink(spec, i) for i in range(N)] for _ in range(D)]
    for d, sc in enumerate(scenes):
        for ex in exs[d]:
            ex.reset(day_steps=sc.T)
    rng = np.random.default_rng(3)
    obs, seen = world.reset(), {"active": 0, "other_pixel": 0}
    for g in range(max(sc.T for sc in scenes) + max(c.lags)):
        act = (rng.random((D, N)) < 0.7).astype(np.int64)
        predicted = np.zeros((D, N))
        for d, sc in enumerate(scenes):
            on = [0 <= g - c.lags[i] < sc.T for i in range(N)]
            for i in range(N):
                if on[i]:
                    exs[d][i].step(obs["lookahead"][d, i])
                    assert exs[d][i].t == obs["local_t"][d, i]
                    got = cls[d][i].observation(exs[d][i], int(obs["soc_level"][d, i]))
                    _eq(got, obs["observation"][d, i], f"observation of satellite {i}", d, g)
                    seen["active"] += 1
            for i in range(N):  # in index order: a sample's message counts for the later ones of the step
                if on[i] and act[d, i] and obs["soc_level"][d, i] >= 5:
                    took = cls[d][i].take(exs[d][i])
                    if took is not None:
                        row, col, v = took
                        predicted[d, i] = v
                        ex, cl = exs[d][i], cls[d][i]
                        jb = cl._best(ex, None)[0]  # the base choice: the first pixel of the best class
                        seen["other_pixel"] += int((row, col) != (ex.t + cl._dt[jb], cl.col + cl._dj[jb]))
                        for j in range(N):
                            if j != i:
                                cls[d][j].mark(row, col)
        alive = g < world.pool.lengths
        obs = world.step(act, active=alive)
        np.testing.assert_array_equal(obs["reward"][..., 0] * alive[:, None], predicted.astype(np.float32), err_msg=f"g={g}")
    assert seen["active"] > 500 and (seen["other_pixel"] > 10) == c.crosslink  # the messages moved samples
