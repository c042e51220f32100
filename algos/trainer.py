"""The one trainer loop behind every method (DP oracle, heuristics, Q-learning, BC, DQN, PPO).

Every method is trained, checkpointed, resumed, evaluated, selected and saved by the same loop,
:class:`Trainer`; a method plugs in as a :class:`Learner`. The loop is, in full::

    for batch in learner.batches():              # the method's data source
        if budget reached: break                 # iterations / frames / seconds
        metrics = learner.update(batch)          # one optimisation step
        iterations += 1; frames += learner.frames(batch)
        log(metrics)                             # metrics.csv (+ TensorBoard when installed)
        if evaluation due:                       # every N iterations / frames / seconds
            score = mean % of DP optimum of learner.planner() on the validation days
            if score > best: save the planner as the model file (best on validation)
        if checkpoint due: save checkpoint.pt    # learner.state_dict() + loop counters

The Learner interface
---------------------
A learner is built by a factory registered under its method name with
:func:`dtlab.algos.registry.register_learner`::

    @register_learner("dqn_features", params=DQN_PARAMS)   # schema of the config's ``params``
    def make(params: dict, ctx: TrainContext) -> Learner: ...

``params`` has been checked against the schema (unknown keys and wrong types are rejected) and
filled with defaults; ``ctx`` holds the training and validation days, the battery, the variant, the
seed, the run folder and the device. The learner (:class:`dtlab.algos.base.Learner`) implements

* ``batches() -> Iterator``: its data source, **starting from its current position** (after
  :meth:`Learner.load_state_dict` on resume). A backward sweep yields one unit of work per day, a
  demonstration dataset yields minibatches, DQN/PPO yield the TensorDicts of a torchrl
  ``Collector``. It may be finite (the loop then ends when it is exhausted) or infinite (then a
  budget is required).
* ``update(batch) -> dict[str, float]``: consume the batch (one optimisation step, or several
  epochs over it for PPO); returns scalar metrics to log. After ``update`` returns, ``state_dict``
  must describe a state from which ``batches()`` resumes with the *next* batch.
* ``frames(batch) -> int``: environment transitions the batch holds (``batch.numel()`` for a
  collector batch); the frame budget and frame-based schedules count these.
* ``planner() -> Planner``: the current policy as an independent snapshot (later updates must not
  change it); :meth:`Planner.save` writes it as the model file.
* ``state_dict() / load_state_dict(state)``: everything needed to resume (parameters, optimiser,
  replay buffer or its position, RNG states, position in the data source); saved with
  ``torch.save``.
* optional: ``total_batches`` (length of a finite source, for the progress bar), ``model_suffix``
  (model file extension), ``planner_name`` (the :mod:`dtlab.algos.registry` loader that reads the model
  file back), ``summary()`` (extra facts for ``summary.json``), ``close()`` (release collectors).

DQN and PPO therefore plug in unchanged: ``batches()`` iterates a ``torchrl.collectors.Collector``
over the batched env of the training days, ``update`` runs the torchrl loss on the batch (via a
replay buffer for DQN), ``frames`` is ``batch.numel()``, and ``planner()`` wraps the greedy network.

Runs and files
--------------
A run folder holds ``config.json`` (resolved config), ``metrics.csv`` (one row per logged
iteration and one per evaluation, column ``kind`` = ``train`` | ``val``), ``checkpoint.pt``, the
model file ``model<suffix>`` (the best planner on validation, or the last one with
``select: last``) and ``summary.json``. :func:`fit` is the single entry the CLI and the reproduce
runner call for every method.

Trainer options (the ``trainer:`` section of a method config, see :data:`dtlab.algos.schema.TRAINER_FIELDS`):
``max_iterations``, ``max_frames``, ``max_seconds`` (budget; the first reached stops the run),
``eval_every``, ``eval_every_frames``, ``eval_every_seconds`` (evaluation schedule; the loop also
evaluates once at the end), ``checkpoint_every`` (iterations; default: at every evaluation),
``log_every``, ``select`` (``best_val`` | ``last``), ``tensorboard``.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from dtlab.algos.base import DayInput, Learner, Planner, TrainContext, variant_name
from dtlab.algos.evaluate import day_input, evaluate_days, mean_percent
from dtlab.algos.metrics import MetricsLog
from dtlab.algos.registry import get_planner, learner_params, make_learner
from dtlab.algos.seeding import deterministic_run
from dtlab.algos.schema import METHOD_CONFIG_KEYS, TRAINER_FIELDS, ConfigError, check_resume, check_section
from dtlab.envs.battery import Battery
from dtlab.envs.files import atomic_write_text

__all__ = ["fit", "Trainer", "apply_quick", "apply_sections", "split_config", "infer_scenario", "day_input", "evaluate_days",
           "mean_percent", "ConfigError"]


def infer_scenario(days: Sequence[Any]) -> str | None:
    """``cloud`` | ``storm`` from the days' scenes or names (benchmark days are ``cloud-d07`` ...)."""
    from dtlab.envs.scenarios import SCENARIOS

    for d in days:
        sc = getattr(getattr(d, "scene", None), "scenario", None) if isinstance(d, DayInput) else None
        if sc in SCENARIOS:
            return sc
        name = str(getattr(d, "name", ""))
        head = name.split("-")[0]
        if head in SCENARIOS:
            return head
    return None


def _merge_section(method: str, config: dict, section, where: str) -> dict:
    """``config`` with the ``{params?, trainer?}`` overrides of ``section`` (named ``where``) merged in."""
    if section is None:
        return config
    if not isinstance(section, dict) or set(section) - {"params", "trainer"}:
        raise ConfigError(f"config for {method!r}: {where} must be a mapping with keys params and/or trainer, got {section!r}")
    for sec in ("params", "trainer"):
        if section.get(sec):
            if not isinstance(section[sec], dict):
                raise ConfigError(f"config for {method!r}: {where}.{sec} must be a mapping")
            config[sec] = {**(config.get(sec) or {}), **section[sec]}
    return config


def apply_quick(method: str, config: dict | None) -> dict:
    """The config with its ``quick: {params?, trainer?}`` overrides merged in (and removed)."""
    config = dict(config or {})
    return _merge_section(method, config, config.pop("quick", None), "quick")


def apply_sections(method: str, config: dict | None, scenario: str | None = None, quick: bool = False) -> dict:
    """The config a run of ``scenario`` uses: the entry of its ``scenarios: {cloud|storm: {params?,
    trainer?}}`` section merged in (the section removed; ``scenario=None``, as for scene files: no
    entry), then, with ``quick``, its ``quick`` overrides (docs/learners.md, "Configs")."""
    from dtlab.envs.scenarios import SCENARIOS

    config = dict(config or {})
    per = config.pop("scenarios", None)
    if per is not None:
        if not isinstance(per, dict) or set(per) - set(SCENARIOS):
            raise ConfigError(f"config for {method!r}: scenarios must map scenario names ({', '.join(sorted(SCENARIOS))}) "
                              f"to {{params?, trainer?}}, got {per!r}")
        if scenario is not None:
            config = _merge_section(method, config, per.get(scenario), f"scenarios.{scenario}")
    return apply_quick(method, config) if quick else config


def split_config(method: str, config: dict | None) -> tuple[dict, dict]:
    """Validate a method config ``{method?, params?, trainer?, description?, quick?, scenarios?}``:
    ``(params, trainer)`` of the base sections.

    The ``quick`` section and every ``scenarios`` entry are validated too (by merging each into a copy)
    so a typo there fails early.
    """
    config = {} if config is None else config
    if not isinstance(config, dict):
        raise ConfigError(f"config for {method!r}: expected a mapping, got {type(config).__name__}")
    unknown = sorted(set(config) - set(METHOD_CONFIG_KEYS))
    if unknown:
        raise ConfigError(f"config for {method!r}: unknown key {unknown[0]!r}; expected one of {list(METHOD_CONFIG_KEYS)}")
    if "method" in config and config["method"] != method:
        raise ConfigError(f"config is for method {config['method']!r}, not {method!r}")
    if config.get("scenarios") is not None:
        apply_sections(method, {"scenarios": config["scenarios"]})  # the section's own shape
        for scen in config["scenarios"]:
            split_config(method, apply_sections(method, config, scen))
        config = {k: v for k, v in config.items() if k != "scenarios"}
    if config.get("quick") is not None:
        split_config(method, apply_quick(method, config))
        config = {k: v for k, v in config.items() if k != "quick"}
    schema = learner_params(method)
    params = check_section(config.get("params"), schema, f"{method}.params") if schema is not None else dict(config.get("params") or {})
    trainer = check_section(config.get("trainer"), TRAINER_FIELDS, f"{method}.trainer")
    return params, trainer


@dataclass
class LoopState:
    """Counters of the loop (saved in the checkpoint)."""

    iterations: int = 0
    frames: int = 0
    seconds: float = 0.0
    best_score: float = -math.inf
    best_iteration: int = -1
    last_eval_iteration: int = -1
    last_eval_frames: int = 0
    last_eval_seconds: float = 0.0
    last_ckpt_iteration: int = 0
    evaluations: int = 0
    stopped_by: str = ""
    history: list = field(default_factory=list)  # (iteration, frames, val score)


class _DeferredInterrupt:
    """While a run trains, the first SIGINT (Ctrl-C) only sets :attr:`requested`: the loop stops
    after the iteration it interrupted and checkpoints there, so a resume continues exactly. A
    second SIGINT interrupts at once (the last checkpoint is kept). Outside the main thread, where
    handlers cannot be set, SIGINT keeps its usual meaning."""

    def __init__(self):
        import signal
        import threading

        self.requested = False
        self._previous = None
        if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
            self._previous = signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        import sys

        print("dtlab: stopping after this iteration, at a checkpoint (Ctrl-C again: stop now)", file=sys.stderr, flush=True)

    def restore(self) -> None:
        if self._previous is not None:
            import signal

            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


class Trainer:
    """Runs one :class:`Learner` under a trainer config (see :data:`TRAINER_FIELDS`)."""

    def __init__(self, learner: Learner, val_days: Sequence[Any], battery: Battery, run_dir: str | Path,
                 trainer_config: dict | None = None, progress: bool = False, resume: bool = False,
                 meta: dict | None = None, on_eval: Callable[["Trainer", Planner, float], None] | None = None,
                 variant=None):
        self.learner = learner
        self.val_days = list(val_days)
        self.battery = battery
        self.variant = variant
        self.run_dir = Path(run_dir)
        self.cfg = check_section(trainer_config, TRAINER_FIELDS, "trainer")
        self.progress = progress
        self.resume = resume
        self.meta = meta or {}
        self.on_eval = on_eval
        self.state = LoopState()
        self.model_path = self.run_dir / f"model{learner.model_suffix}"
        self.checkpoint_path = self.run_dir / "checkpoint.pt"

    # -- persistence --
    def save_checkpoint(self) -> None:
        from dtlab.algos.model_file import write_checkpoint

        blob = {"trainer": self.state.__dict__, "learner": self.learner.state_dict(), "method": self.learner.name,
                "meta": self.meta}
        write_checkpoint(blob, self.checkpoint_path)
        self.state.last_ckpt_iteration = self.state.iterations

    def load_checkpoint(self) -> bool:
        """Restore from ``checkpoint.pt`` when it exists; returns whether it did (``ConfigError``
        when the file is damaged or is not a checkpoint: it is read as data only)."""
        from dtlab.algos.model_file import read_checkpoint

        if not self.checkpoint_path.exists():
            return False
        try:
            blob = read_checkpoint(self.checkpoint_path)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        if blob.get("method") != self.learner.name:
            raise ConfigError(f"checkpoint {self.checkpoint_path} is for method {blob.get('method')!r}, not {self.learner.name!r}")
        try:
            self.learner.load_state_dict(blob["learner"])
            self.state = LoopState(**blob["trainer"])
        except (ValueError, KeyError, TypeError, RuntimeError) as exc:
            raise ConfigError(f"--resume: {self.checkpoint_path} does not fit this run ({type(exc).__name__}: {exc})") from None
        return True

    def _save_model(self, planner: Planner) -> None:
        planner.save(self.model_path)  # every planner's save is atomic (dtlab.envs.files)

    # -- schedule --
    def _budget_hit(self) -> str:
        c, s = self.cfg, self.state
        if c["max_iterations"] is not None and s.iterations >= c["max_iterations"]:
            return "iterations"
        if c["max_frames"] is not None and s.frames >= c["max_frames"]:
            return "frames"
        if c["max_seconds"] is not None and s.seconds >= c["max_seconds"]:
            return "seconds"
        return ""

    def _eval_due(self) -> bool:
        c, s = self.cfg, self.state
        if c["eval_every"] is not None and s.iterations - max(s.last_eval_iteration, 0) >= c["eval_every"]:
            return True
        if c["eval_every_frames"] is not None and s.frames - s.last_eval_frames >= c["eval_every_frames"]:
            return True
        if c["eval_every_seconds"] is not None and s.seconds - s.last_eval_seconds >= c["eval_every_seconds"]:
            return True
        return False

    def _ckpt_due(self, evaluated: bool) -> bool:
        every = self.cfg["checkpoint_every"]
        if every is None:
            return evaluated
        return self.state.iterations - self.state.last_ckpt_iteration >= every

    # -- evaluation --
    def evaluate(self) -> float:
        """Mean percent of the DP optimum on the validation days; keeps the best planner."""
        s = self.state
        planner = self.learner.planner()
        t0 = time.perf_counter()
        results = evaluate_days(planner, self.val_days, self.battery, "val", variant=self.variant)
        score = mean_percent(results)
        dt = time.perf_counter() - t0
        s.last_eval_iteration, s.last_eval_frames, s.last_eval_seconds = s.iterations, s.frames, s.seconds
        s.evaluations += 1
        s.history.append((s.iterations, s.frames, score))
        metrics = {"val_percent": score, "eval_s": dt}
        if results:
            metrics["val_min_percent"] = float(min(r.percent_of_optimum for r in results))
        select_last = self.cfg["select"] == "last" or not self.val_days
        if select_last or score > s.best_score:
            s.best_score, s.best_iteration = (score if results else s.best_score), s.iterations
            self._save_model(planner)
        metrics["best_val_percent"] = s.best_score
        self.log.log("val", s.iterations, s.frames, s.seconds, metrics)
        if self.on_eval is not None:
            self.on_eval(self, planner, score)
        return score

    # -- run --
    def run(self) -> Path:
        """Train until the budget or the data source ends; returns the model file path."""
        from tqdm.auto import tqdm

        self.run_dir.mkdir(parents=True, exist_ok=True)
        resumed = self.load_checkpoint() if self.resume else False
        if not resumed and self.checkpoint_path.exists():
            self.checkpoint_path.unlink()
        self.log = MetricsLog(self.run_dir / "metrics.csv", self.cfg["tensorboard"], resume=resumed)
        if resumed:
            self.log.truncate(self.state.iterations)
        c, s, L = self.cfg, self.state, self.learner
        finite = L.total_batches is not None
        if not finite and all(c[k] is None for k in ("max_iterations", "max_frames", "max_seconds")):
            raise ConfigError(f"{L.name}: its data source is unbounded; set trainer.max_iterations, max_frames or max_seconds")
        unit, total = self._progress_unit()
        bar = tqdm(total=total, initial=self._progress_value(unit), desc=f"train {L.name}", unit=unit,
                   disable=not self.progress, leave=False, dynamic_ncols=True)
        s.stopped_by = ""
        t_start = time.perf_counter() - s.seconds
        at_boundary = False  # between two iterations: the state a checkpoint may describe
        stop = _DeferredInterrupt()
        try:
            it = iter(L.batches())
            while True:
                s.seconds = time.perf_counter() - t_start
                if stop.requested:  # Ctrl-C arrived during the last iteration: stop here, where a checkpoint is exact
                    at_boundary = True
                    raise KeyboardInterrupt
                hit = self._budget_hit()
                if hit:
                    s.stopped_by = hit
                    break
                try:
                    batch = next(it)
                except StopIteration:
                    s.stopped_by = "data"
                    break
                before = self._progress_value(unit)
                metrics = L.update(batch)
                s.iterations += 1
                s.frames += int(L.frames(batch))
                s.seconds = time.perf_counter() - t_start
                if s.iterations % c["log_every"] == 0:
                    self.log.log("train", s.iterations, s.frames, s.seconds, metrics or {})
                evaluated = False
                if self._eval_due():
                    self.evaluate()
                    evaluated = True
                    bar.set_postfix(val=f"{s.history[-1][2]:.2f}%", best=f"{s.best_score:.2f}%")
                if self._ckpt_due(evaluated):
                    self.save_checkpoint()
                bar.update(self._progress_value(unit) - before)
            s.seconds = time.perf_counter() - t_start
            if s.last_eval_iteration != s.iterations or not self.model_path.exists():
                self.evaluate()
            self.save_checkpoint()
        except KeyboardInterrupt:
            s.seconds = time.perf_counter() - t_start
            s.stopped_by = "interrupted"
            if at_boundary:  # a second Ctrl-C (mid-iteration) keeps the last checkpoint instead
                self.save_checkpoint()
            raise
        finally:
            stop.restore()
            bar.close()
            self.log.close()
            L.close()
        self._write_summary()
        return self.model_path

    def _progress_unit(self) -> tuple[str, float | None]:
        c, L = self.cfg, self.learner
        if c["max_iterations"] is not None or (L.total_batches is not None and c["max_frames"] is None and c["max_seconds"] is None):
            n = [x for x in (c["max_iterations"], L.total_batches) if x is not None]
            return "it", min(n) if n else None
        if c["max_frames"] is not None:
            return "frames", c["max_frames"]
        if c["max_seconds"] is not None:
            return "s", c["max_seconds"]
        return "it", L.total_batches

    def _progress_value(self, unit: str) -> float:
        s = self.state
        return {"it": s.iterations, "frames": s.frames, "s": round(s.seconds, 1)}[unit]

    def _write_summary(self) -> None:
        s = self.state
        summ = {
            "method": self.learner.name,
            **self.meta,
            "iterations": s.iterations,
            "frames": s.frames,
            "seconds": round(s.seconds, 3),
            "stopped_by": s.stopped_by,
            "evaluations": s.evaluations,
            "best_val_percent": None if not math.isfinite(s.best_score) else s.best_score,
            "best_iteration": s.best_iteration,
            "select": "last" if not self.val_days else self.cfg["select"],
            "model_path": str(self.model_path),
            **{f"learner_{k}": v for k, v in self.learner.summary().items()},
        }
        atomic_write_text(self.run_dir / "summary.json", json.dumps(summ, indent=2, default=_jsonable) + "\n")


def _day_records(days: Sequence[Any], battery: Battery) -> list[str]:
    """``name:fingerprint`` of each day (the fingerprint hashes its per-step rewards), so a resumed
    run can tell other days from its own even when the names agree."""
    out = []
    for i, d in enumerate(days):
        di = day_input(d, battery, i)
        digest = hashlib.sha1(np.ascontiguousarray(di.tables.best_reward("disk")).tobytes()).hexdigest()[:12]
        out.append(f"{di.name}:{digest}")
    return out


#: trainer keys a resumed run may change (its budget); every other setting must match the run's
BUDGET_KEYS = ("max_iterations", "max_frames", "max_seconds")


def _without_budget(resolved: dict) -> dict:
    out = {k: v for k, v in resolved.items() if k != "budget_history"}
    if isinstance(out.get("trainer"), dict):
        out["trainer"] = {k: v for k, v in out["trainer"].items() if k not in BUDGET_KEYS}
    return out


def _jsonable(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def _settings(method_name: str, params: dict, tcfg: dict, seed: int, quick: bool, scenario, variant, battery: Battery) -> dict:
    """What ``config.json`` records of a run besides its days (a resume must match it)."""
    return {"method": method_name, "params": params, "trainer": tcfg, "seed": int(seed), "quick": bool(quick),
            "scenario": scenario, "variant": variant_name(variant), "variant_options": variant.as_dict(),
            "battery": battery.__dict__}


def check_resume_settings(run_dir: str | Path, method_name: str, config: dict | None, seed: int, battery: Battery,
                          quick: bool = False, scenario: str | None = None, variant=None) -> None:
    """Before any day is built: refuse (``ConfigError``, one line naming the first difference) to
    resume ``run_dir`` with a method config, seed, quick flag, scenario, variant or battery other
    than its ``config.json`` records. The days themselves are compared by :func:`fit`; this check
    runs first so that a resume of, say, a full-benchmark run as ``--quick`` (or the reverse) is
    refused before the benchmark is loaded."""
    from dtlab.envs import variants

    cfg_path = Path(run_dir) / "config.json"
    if not cfg_path.is_file():
        return
    try:
        recorded = json.loads(cfg_path.read_text())
        if not isinstance(recorded, dict):
            raise ValueError
    except (OSError, ValueError):
        raise ConfigError(f"--resume: {cfg_path} is unreadable; start a new run") from None
    params, tcfg = split_config(method_name, apply_sections(method_name, config, scenario, quick))
    current = _settings(method_name, params, tcfg, seed, quick, scenario, variants.coerce(variant), battery)
    if scenario is None:  # scene files: fit infers it from the days
        del current["scenario"]
    current = json.loads(json.dumps(current, default=_jsonable))
    keys = set(current) & set(recorded)  # a run recorded by an older dtlab may lack a key
    check_resume({k: v for k, v in _without_budget(recorded).items() if k in keys},
                 {k: v for k, v in _without_budget(current).items() if k in keys}, cfg_path)


# ----------------------------------------------------------------------------------------------
# the single entry
# ----------------------------------------------------------------------------------------------
def fit(method_name: str, config: dict | None, train_days: Sequence[Any], val_days: Sequence[Any], run_dir: str | Path,
        battery: Battery | None = None, seed: int = 0, progress: bool = False, resume: bool = False,
        device: str = "cpu", quick: bool = False, scenario: str | None = None,
        on_eval: Callable[[Trainer, Planner, float], None] | None = None, variant=None) -> tuple[Planner, Path]:
    """Train ``method_name`` with ``config`` on ``train_days``, selecting on ``val_days``.

    Args:
        method_name: a name of :func:`dtlab.algos.registry.learner_names` (``qlearning``,
            ``qlearning_egreedy``, ``bc``, ``dqn_features`` ..., and the parameter-free ``dp`` and
            heuristics).
        config: the method config ``{method?, params?, trainer?, description?}`` (e.g. a parsed
            ``configs/methods/*.yaml``); validated, unknown keys and wrong types raise
            :class:`ConfigError`.
        train_days / val_days: benchmark ``Day`` objects (or ``DayInput`` / ``SceneTables``).
        run_dir: run folder (created); holds the config, metrics, checkpoint, model and summary.
        battery: battery rule (default :class:`Battery()`).
        seed: seed of every random choice of the learner; the run is deterministic given it
            (:func:`dtlab.algos.seeding.deterministic_run` seeds the global generators and runs torch on
            one thread unless the method's ``params.threads`` says otherwise).
        progress: show a tqdm progress bar.
        resume: continue from ``run_dir/checkpoint.pt`` when it exists; every setting but the
            trainer's budget (``max_iterations``, ``max_frames``, ``max_seconds``) must equal the run's
            ``config.json`` (``ConfigError`` names the first difference); a new budget is recorded
            there under ``budget_history``.
        device: torch device for learners that use one.
        quick: apply the config's ``quick:`` overrides (smaller budgets for smoke runs).
        scenario: ``cloud`` | ``storm`` (default: inferred from the days' names or scenes).
        on_eval: called as ``on_eval(trainer, planner, val_score)`` after every validation
            evaluation (ablations record each candidate model; it must not influence selection).
        variant: the variant's options (:mod:`dtlab.envs.variants`; ``None``: the base problem).

    Returns:
        ``(planner, model_path)``: the selected planner (best on validation, read back from the
        model file, so it is exactly what ``dtlab solve --model model_path`` uses) and its file.
    """
    battery = battery or Battery()
    params, tcfg = split_config(method_name, apply_sections(method_name, config, scenario, quick))
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    scenario = scenario or infer_scenario(list(train_days) + list(val_days))
    ctx = TrainContext(list(train_days), list(val_days), battery, int(seed), run_dir, device, progress, scenario, variant)
    variant = ctx.variant
    resolved = {**_settings(method_name, params, tcfg, seed, quick, scenario, variant, battery),
                "train_days": _day_records(train_days, battery), "val_days": _day_records(val_days, battery)}
    cfg_path = run_dir / "config.json"
    if resume and cfg_path.exists():  # a resumed run continues only with the settings it started with
        try:
            recorded = json.loads(cfg_path.read_text())
        except (OSError, ValueError):
            raise ConfigError(f"--resume: {cfg_path} is unreadable; start a new run") from None
        current = json.loads(json.dumps(resolved, default=_jsonable))
        check_resume(_without_budget(recorded), _without_budget(current), cfg_path)
        old_budget = {k: recorded["trainer"].get(k) for k in BUDGET_KEYS}
        if old_budget != {k: current["trainer"].get(k) for k in BUDGET_KEYS}:  # a longer (or shorter) budget: recorded
            current["budget_history"] = list(recorded.get("budget_history", [])) + [old_budget]
            atomic_write_text(cfg_path, json.dumps(current, indent=2) + "\n")
    else:
        atomic_write_text(cfg_path, json.dumps(resolved, indent=2, default=_jsonable) + "\n")
    with deterministic_run(int(seed), threads=1):  # every global RNG seeded, torch on one thread (dtlab.algos.seeding)
        learner = make_learner(method_name, params, ctx)
        trainer = Trainer(learner, val_days, battery, run_dir, tcfg, progress, resume, meta={"seed": int(seed)},
                          on_eval=on_eval, variant=variant)
        model_path = trainer.run()
    planner = learner.load_planner(model_path, variant)
    if planner is None:
        planner = get_planner(learner.planner_name, model_path, variant=variant)
    return planner, model_path
