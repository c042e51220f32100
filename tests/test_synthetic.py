"""The synthetic generator: class shares, determinism, spatial correlation, benchmark cache."""

from __future__ import annotations

import numpy as np
import pytest

from dtlab.envs.benchmark import Benchmark, BenchmarkSpec
from dtlab.envs.scenarios import SCENARIOS
from dtlab.envs.synthetic import FieldSpec, generate_scene


@pytest.mark.parametrize("scenario", ["cloud", "storm"])
@pytest.mark.parametrize("spectrum", ["gaussian", "powerlaw"])
def test_class_shares(scenario, spectrum):
    s = generate_scene(scenario, T=20_000, seed=3, spec=FieldSpec(40, 30, spectrum))
    shares = np.bincount(s.classes.ravel(), minlength=3)[:3] / s.classes.size
    np.testing.assert_allclose(shares, SCENARIOS[scenario].shares, atol=2e-3)
    assert s.classes.dtype == np.uint8 and s.classes.shape == (20_000, 201)


def test_deterministic_by_seed_and_seeds_differ():
    a = generate_scene("cloud", T=3000, seed=7)
    b = generate_scene("cloud", T=3000, seed=7)
    c = generate_scene("cloud", T=3000, seed=8)
    assert np.array_equal(a.classes, b.classes)
    assert (a.classes != c.classes).mean() > 0.2


def test_scale_controls_correlation():
    def same_as_neighbour(scale):
        s = generate_scene("cloud", T=20_000, seed=1, spec=FieldSpec(scale, scale)).classes
        return (s[1:] == s[:-1]).mean()

    assert same_as_neighbour(40) > same_as_neighbour(5) + 0.05


def test_bad_field_spec():
    with pytest.raises(ValueError, match="scales"):
        FieldSpec(0, 10)
    with pytest.raises(ValueError, match="spectrum"):
        FieldSpec(10, 10, "pink")
    with pytest.raises(ValueError, match="scenario"):
        generate_scene("fog", T=10)


def test_benchmark_cache_reuses_files(tmp_path):
    spec = BenchmarkSpec("storm", (1, 1, 1), T=500, seed=5)
    b1 = Benchmark(spec, cache_dir=tmp_path)
    mtimes = [d.scene_path.stat().st_mtime_ns for d in b1.days]
    b2 = Benchmark(spec, cache_dir=tmp_path)
    assert [d.scene_path.stat().st_mtime_ns for d in b2.days] == mtimes
    assert [d.split for d in b2.days] == ["train", "val", "test"]
    assert np.array_equal(b2.days[2].scene.classes, generate_scene("storm", 500, seed=7, spec=spec.field).classes)
    np.testing.assert_array_equal(b2.days[0].tables.best_reward(), b1.days[0].tables.best_reward())
