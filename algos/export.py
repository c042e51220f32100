"""Flight-ready policies: a learned planner as an ONNX, TorchScript or npz policy with its
``spec.json`` and a plain-numpy feature extractor, a replay of the export through the world, and
its per-decision latency (docs/export.md). Exportable: the base problem, the variants whose agent
state is ``(t, SOC)`` with a periodic timeline (the eclipse variant), those whose agent also
points its primary at a cell of a grid (the slew variant: the grid travels as ``cells.npz``), and
one satellite's policy of a formation sharing its targets (the constellation variant's IPPO and
MAPPO actors: the formation travels in ``spec.json``, the others' samples come as messages).

An export folder holds

* ``policy.onnx`` | ``policy.pt`` (TorchScript) | ``policy.npz``: the network, or the table;
* ``features.py``: the reference feature extractor (numpy only; :mod:`dtlab.algos.export_features`);
* ``policy_numpy.py``: the table policies and BC's thresholds (numpy only; :mod:`dtlab.algos.export_policies`);
* ``timeline.npz`` (variants with a timeline): one period of the per-step recharge, context and
  extra features (read by ``features.py`` ``PassTimeline``);
* ``cells.npz`` (variants with pointing cells): the cells, their footprints and the moves (read by
  ``features.py`` ``PointingCells``);
* ``spec.json``: inputs in order (units, ranges, how each is computed), outputs, the action rule,
  the battery and geometry, the variant, the source model and the dtlab version and commit, and
  the SHA-256 of every file (a TorchScript policy is loaded only after its hash is checked).
"""

from __future__ import annotations

import importlib.util
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from dtlab.envs.files import sha256_file

FORMAT = "dtlab-export"
FORMAT_VERSION = 1
FORMATS = ("onnx", "torchscript", "npz")
POLICY_FILES = {"onnx": "policy.onnx", "torchscript": "policy.pt", "npz": "policy.npz"}
NETWORK_METHODS = ("bc", "dqn_features", "ppo_features", "dqn_image", "ppo_image", "bc_image")
TABLE_METHODS = ("qlearning", "qlearning_egreedy", "mpc")
FORMATION_METHODS = ("ippo", "mappo", "bc_joint")
EXPORTABLE = NETWORK_METHODS + TABLE_METHODS + FORMATION_METHODS
SOURCES = {"features.py": "export_features.py", "policy_numpy.py": "export_policies.py"}
TIMELINE_FILE = "timeline.npz"
CELLS_FILE = "cells.npz"

SCENE_FEATURES = [
    ("primary_presence_low", "1 if a class-0 (low) pixel is in the primary disk, else 0"),
    ("primary_presence_medium", "1 if a class-1 (medium) pixel is in the primary disk"),
    ("primary_presence_high", "1 if a class-2 (high) pixel is in the primary disk"),
    ("lookahead_presence_low", "1 if a class-0 pixel is in the lookahead view"),
    ("lookahead_presence_medium", "1 if a class-1 pixel is in the lookahead view"),
    ("lookahead_presence_high", "1 if a class-2 pixel is in the lookahead view"),
    ("primary_fraction_low", "class-0 pixels in the primary disk / the disk's pixel count"),
    ("primary_fraction_medium", "class-1 pixels in the primary disk / the disk's pixel count"),
    ("primary_fraction_high", "class-2 pixels in the primary disk / the disk's pixel count"),
    ("lookahead_fraction_low", "class-0 pixels in the lookahead view / the view's pixel count"),
    ("lookahead_fraction_medium", "class-1 pixels in the lookahead view / the view's pixel count"),
    ("lookahead_fraction_high", "class-2 pixels in the lookahead view / the view's pixel count"),
]
RICH_FEATURES = [
    ("dist_ge0", "steps s in 1..H to the first step whose sample earns class >= 0, / H (1 if none)"),
    ("dist_ge1", "steps to the first step whose sample earns class >= 1, / H (1 if none)"),
    ("dist_ge2", "steps to the first step whose sample earns class 2, / H (1 if none)"),
    ("share_eq2", "share of the steps t+1..t+H whose sample earns class 2"),
    ("share_ge1", "share of the steps t+1..t+H whose sample earns class >= 1"),
]


class ExportError(ValueError):
    """A model, folder or spec that cannot be exported or checked (one line, naming the file)."""


# ----------------------------------------------------------------------------------------------
# reading the source model
# ----------------------------------------------------------------------------------------------
def model_method(path: str | Path) -> str:
    """The method a dtlab model file was written by (``ExportError`` for anything else)."""
    from dtlab.envs.files import FileProblem, check_regular_file

    path = Path(path)
    try:
        check_regular_file(path, "model")
    except FileProblem as exc:
        raise ExportError(str(exc)) from None
    method = None
    try:
        if path.suffix == ".npz":
            from dtlab.envs.files import read_npz

            method = str(read_npz(path, "model", required=("method",))["method"])
        else:
            import torch

            blob = torch.load(path, map_location="cpu", weights_only=True)
            method = blob.get("method") if isinstance(blob, dict) else None
    except Exception:  # noqa: BLE001 - any unreadable file is "not a dtlab model"
        method = None
    if not isinstance(method, str):
        raise ExportError(f"{path}: not a dtlab model file (no method recorded in it)")
    if method not in EXPORTABLE:
        raise ExportError(f"{path}: a model of method {method!r}, which dtlab export does not know; "
                          f"exportable methods: {', '.join(EXPORTABLE)}")
    return method


def export_timeline(variant, battery):
    """The :class:`~dtlab.envs.timeline.Timeline` of one period of ``variant``'s passes (what an
    export carries); ``ExportError`` for a variant that has none (its agent state is more than ``(t,
    SOC)``, or its timeline is not periodic)."""
    from dtlab.envs import variants

    opts = variants.coerce(variant)
    tl = variants.of(opts).periodic_timeline(battery, opts)
    if tl is None:
        raise ExportError(f"dtlab export covers the base problem and the variants whose agent state is (t, SOC) with a "
                          f"periodic timeline (eclipse) or a pointing cell (slew); the {opts.variant} variant's inputs "
                          "(its satellites' shared targets) have no reference extractor yet")
    return tl


def export_data(variant, geometry=None) -> dict | None:
    """What the variant's agents read beyond ``(t, SOC)`` and a timeline (``Variant.export_data``)."""
    from dtlab.envs import variants
    from dtlab.envs.geometry import Geometry

    opts = variants.coerce(variant)
    return variants.of(opts).export_data(opts, geometry or Geometry())


def _cells_of(data: dict | None) -> dict | None:
    """The arrays of pointing cells an export carries (``cells.npz``) in :func:`export_data`'s
    answer (``None``: the agent does not point at cells)."""
    return data["arrays"] if data is not None and data["kind"] == "cells" else None


def _recorded_options(path: Path, planner) -> tuple[str, dict] | None:
    """``(variant, options)`` the model was trained with: the network's own record, else its run
    folder's ``config.json`` (``None`` when neither says)."""
    arch = getattr(planner, "arch", None)
    if isinstance(arch, dict) and isinstance(arch.get("variant_options"), dict):
        return str(arch.get("variant", "base")), arch["variant_options"]
    cfg = path.parent / "config.json"
    try:
        doc = json.loads(cfg.read_text()) if cfg.is_file() else None
    except (OSError, ValueError):
        return None
    if isinstance(doc, dict) and isinstance(doc.get("variant_options"), dict) and isinstance(doc.get("variant"), str):
        return doc["variant"], doc["variant_options"]
    return None


def load_source(path: str | Path, variant=None, battery=None, timeline=None, geometry=None):
    """``(method, planner)`` of a dtlab model file trained in ``variant`` (default: the base
    problem) with the variant's options: ``ExportError`` when the model says otherwise
    (``timeline``: the variant's :func:`export_timeline`, when the caller has it; ``geometry``:
    the sensor geometry, default dtlab's)."""
    from dtlab.algos.registry import get_planner
    from dtlab.envs import variants
    from dtlab.envs.battery import Battery

    path = Path(path)
    method = model_method(path)
    opts = variants.coerce(variant)
    tl = timeline if timeline is not None else export_timeline(opts, battery or Battery())
    try:
        planner = get_planner(method, model=path, variant=opts)
    except ValueError as exc:
        msg = str(exc).splitlines()[0]
        hint = "; give the model's variant and options (--variant ...)" if "variant" in msg else ""
        raise ExportError(f"{msg if msg.startswith(str(path)) else f'{path}: {msg}'}{hint}") from None
    trained = getattr(planner, "variant", None) or "base"
    trained = trained if isinstance(trained, str) else trained.variant
    rec = _recorded_options(path, planner)
    extends = getattr(planner, "plays_extensions", False) and variants.of(opts).plays_as(trained, extensions=True)
    if trained != opts.variant and not extends:
        raise ExportError(f"{path}: a model of the {trained} variant; export it with --variant {trained} "
                          "(and the options it was trained with)")
    if rec is not None and rec[0] != opts.variant:
        raise ExportError(f"{path}: trained in the {rec[0]} variant (its run's config.json); export it with --variant "
                          f"{rec[0]} and the options it was trained with")
    if rec is not None:
        given = opts.as_dict()
        for name, value in given.items():
            if name in rec[1] and rec[1][name] != value:
                raise ExportError(f"{path}: trained with the {opts.variant} option {name} = {rec[1][name]!r}, the "
                                  f"variant given has {value!r}")
    data = export_data(opts, geometry)
    formation = data is not None and data["kind"] == "formation"
    if (method in FORMATION_METHODS) != formation:
        raise ExportError(f"{path}: a {method} model " + ("flies one satellite of a formation; export it with --variant "
                          "constellation and its options" if not formation else
                          "is a single-satellite planner; export it in the satellite's own variant (each satellite "
                          "of a formation runs it on its own track)"))
    if formation:
        n = int(planner.arch["n_agents"])
        if n != data["n_satellites"]:
            raise ExportError(f"{path}: the {method} model flies {n} satellites, the formation given has "
                              f"{data['n_satellites']}")
    _check_inputs(method, planner, tl, path, _cells_of(data))
    return method, planner


def _check_inputs(method: str, planner, tl, path: Path, cells: dict | None = None) -> None:
    """The model reads what the timeline (and the pointing cells) give: its feature width,
    contexts, terminal rows or Q-states."""
    k = tl.n_extras
    if method in FORMATION_METHODS:
        return  # load_source checked the formation's size; its 16 inputs are the world's observation
    if cells is not None:
        P, M = len(cells["cells"]), len(cells["moves"])
        if method in ("qlearning", "qlearning_egreedy"):
            from dtlab.envs.pool import N_QBITS

            if getattr(planner, "state", "presence") == "direction":
                want, got = (16 * M * M * int(planner.battery.n_soc), P), tuple(planner.policy.shape)
            else:
                want, got = N_QBITS * P * int(planner.battery.n_soc), int(len(planner.policy))
        elif method == "bc":
            want = 15 + 2 * M + (P + 2 * _n_window(cells) * P if planner.window else 0)
            got = int(next(m for m in planner.net if hasattr(m, "in_features")).in_features)
        elif method in NETWORK_METHODS and planner.arch["input"] == "features":
            want, got = 15 + 2 * M, int(planner.arch["n_features"])
        else:
            raise ExportError(f"{path}: a {method} model has no export in a variant with pointing cells")
        if want != got:
            raise ExportError(f"{path}: the {method} model reads {got} {'states' if method.startswith('q') else 'inputs'} "
                              f"where this variant gives {want} (was it trained with other slew options?)")
        return
    if method == "bc":
        from dtlab.algos.bc import FEATURE_SETS

        want, got = FEATURE_SETS[planner.features] + k, int(planner._lin[0].in_features)
    elif method in NETWORK_METHODS and planner.arch["input"] == "features":
        want = 13 + k + (5 if planner.arch.get("features") == "rich" else 0)
        got = int(planner.arch["n_features"])
    elif method in ("qlearning", "qlearning_egreedy"):
        want, got = tl.n_context, int(planner.n_context)
    elif method == "mpc":
        want, got = tl.n_context, int(len(planner.g))
    else:
        return
    if want != got:
        raise ExportError(f"{path}: the {method} model reads {got} {'contexts' if method in TABLE_METHODS else 'inputs'} "
                          f"where this variant gives {want} (was it trained for another variant?)")


# ----------------------------------------------------------------------------------------------
# network wrappers. TorchScript: the arithmetic of the planners' act, so its outputs equal theirs
# to the bit. ONNX (fused): the same network with its first layer as one Gemm over the whole input
# (onnxruntime's cost is per operator: fewer operators, faster decisions); its outputs differ from
# the planner's in the last bits, as onnxruntime's kernels do anyway, and --check compares actions.
# ----------------------------------------------------------------------------------------------
def _split_head_module(head):
    import torch
    from torch import nn

    class SplitHeadPairs(nn.Module):
        """``(soc (N, 1), emb (N, E)) -> (N, n_out)`` exactly as ``SplitHead.pairs``."""

        def __init__(self):
            super().__init__()
            self.w_emb = nn.Parameter(head.first.weight.detach()[:, 1:].T.contiguous(), requires_grad=False)
            self.w_soc = nn.Parameter(head.first.weight.detach()[:, 0].clone(), requires_grad=False)
            self.b = nn.Parameter(head.first.bias.detach().clone(), requires_grad=False)
            self.rest = head.rest

        def forward(self, soc, emb):
            h = torch.clamp(torch.addmm(self.b, emb, self.w_emb) + soc * self.w_soc, min=0.0)
            return self.rest(h)

    return SplitHeadPairs()


def _network_module(method: str, planner, cells: dict | None = None, fused: bool = False):
    """``(module, example inputs, input names, output names)`` of a network planner (``fused``:
    the first layer as one matrix product over the whole input, for ONNX)."""
    import torch
    from torch import nn

    if method in FORMATION_METHODS:
        layers: list = []
        for k, (w, b) in enumerate(planner._layers):  # the shared actor: (in, out) weights, tanh between layers
            lin = nn.Linear(w.shape[0], w.shape[1])
            with torch.no_grad():
                lin.weight.copy_(torch.from_numpy(np.ascontiguousarray(w.T)))
                lin.bias.copy_(torch.from_numpy(b))
            layers += [lin] if k == len(planner._layers) - 1 else [lin, nn.Tanh()]

        class SatelliteActor(nn.Module):
            """``x (N, n_obs) -> logits (N, 2)``: the formation's shared actor for one satellite."""

            def __init__(self):
                super().__init__()
                self.net = nn.Sequential(*layers)

            def forward(self, x):
                return self.net(x)

        return SatelliteActor().eval(), (torch.zeros(1, int(planner.arch["n_obs"])),), ["x"], ["logits"]
    if method == "bc" and cells is not None:
        mlp = planner.net

        class CellBCLogits(nn.Module):
            """``x (N, 15 + 2 M) -> logits (N, 2 M)``: the slew BC network, as its planner runs it."""

            def __init__(self):
                super().__init__()
                self.net = mlp

            def forward(self, x):
                return self.net(x)

        n_in = int(next(m for m in mlp if hasattr(m, "in_features")).in_features)
        return CellBCLogits().eval(), (torch.zeros(1, n_in),), ["x"], ["logits"]
    if method == "bc":
        lin = planner._lin
        presence = planner.features == "presence"  # BC reads the 6 presence bits (and the extras) of the world's features

        class BCLogit(nn.Module):
            """``x (N, F) -> logit (N,)`` exactly as ``BCPlanner.logits_of``."""

            def __init__(self):
                super().__init__()
                W = [m.weight.detach().float().T.contiguous() for m in lin]
                self.w1 = nn.Parameter(W[0][1:].clone(), requires_grad=False)
                self.w_soc = nn.Parameter(W[0][0].clone(), requires_grad=False)
                self.ws = nn.ParameterList([nn.Parameter(w, requires_grad=False) for w in W[1:]])
                self.bs = nn.ParameterList([nn.Parameter(m.bias.detach().float().clone(), requires_grad=False) for m in lin])

            def forward(self, x):
                steps = torch.cat([x[:, 1:7], x[:, 13:]], dim=1) if presence else x[:, 1:]
                h = torch.clamp(torch.addmm(self.bs[0], steps, self.w1) + x[:, :1] * self.w_soc, min=0.0)
                for i in range(len(self.ws) - 1):
                    h = torch.clamp(torch.addmm(self.bs[i + 1], h, self.ws[i]), min=0.0)
                return torch.addmm(self.bs[-1], h, self.ws[-1])[:, 0]

        n_in = 13 + int(planner._lin[0].in_features) - (7 if presence else 13)  # the world's features: 13 + extras
        if not fused:
            return BCLogit().eval(), (torch.zeros(1, n_in),), ["x"], ["logit"]
        W0 = lin[0].weight.detach().float().T  # (1 + steps, H1): the SOC row, then the columns BC reads
        cols = [0, *range(1, 7), *range(13, n_in)] if presence else list(range(n_in))
        first = nn.Linear(n_in, W0.shape[1])
        with torch.no_grad():
            first.weight.zero_()
            first.weight[:, cols] = W0.T  # columns BC does not read weigh 0
            first.bias.copy_(lin[0].bias.detach().float())
        layers: list = [first, nn.ReLU()]
        for m in lin[1:]:
            layers += [m, nn.ReLU()]

        class FusedBCLogit(nn.Module):
            """``x (N, F) -> logit (N,)``: BC's network on the world's features."""

            def __init__(self):
                super().__init__()
                self.net = nn.Sequential(*layers[:-1])

            def forward(self, x):
                return self.net(x)[:, 0]

        return FusedBCLogit().eval(), (torch.zeros(1, n_in),), ["x"], ["logit"]
    net = planner.net
    pairs = _split_head_module(net.head)
    if planner.arch["input"] == "features" and fused:
        head = net.head

        class FusedFeaturePolicy(nn.Module):
            """``x (N, F) -> scores (N, n_out)``: the split head's network on the whole input."""

            def __init__(self):
                super().__init__()
                self.first = head.first
                self.rest = head.rest

            def forward(self, x):
                return self.rest(torch.relu(self.first(x)))

        return FusedFeaturePolicy().eval(), (torch.zeros(1, int(planner.arch["n_features"])),), ["x"], ["scores"]
    if planner.arch["input"] == "features":

        class FeaturePolicy(nn.Module):
            """``x (N, F) -> scores (N, 2)`` exactly as ``DeepPlanner.act`` (the split head)."""

            def __init__(self):
                super().__init__()
                self.pairs = pairs

            def forward(self, x):
                return self.pairs(x[:, :1], x[:, 1:])

        return FeaturePolicy().eval(), (torch.zeros(1, int(planner.arch["n_features"])),), ["x"], ["scores"]

    class ImagePolicy(nn.Module):
        """``(soc (N, 1) float32, pooled (N, 3, gh, gw) uint8) -> scores (N, 2)``."""

        def __init__(self):
            super().__init__()
            self.net = net
            self.pairs = pairs

        def forward(self, soc, pooled):
            return self.pairs(soc, self.net.embed(pooled))

    shape = tuple(int(x) for x in planner.arch["pooled"])
    return ImagePolicy().eval(), (torch.zeros(1, 1), torch.zeros(1, *shape, dtype=torch.uint8)), ["soc", "pooled"], ["scores"]


# ----------------------------------------------------------------------------------------------
# the spec
# ----------------------------------------------------------------------------------------------
def _feature_columns(feature_set: str, capacity: int, extra_names=()) -> list[dict]:
    cols = [{"name": "soc", "unit": "fraction of capacity", "range": [0.0, 1.0],
             "computed": f"float32(SOC) / float32({capacity}) (SOC in percent, an integer)"}]
    for name, how in SCENE_FEATURES:
        cols.append({"name": name, "unit": "1", "range": [0.0, 1.0], "computed": how})
    for i, name in enumerate(extra_names):
        cols.append({"name": name, "unit": "1", "range": [0.0, 1.0],
                     "computed": f"the timeline's extra feature {i} of the step ({TIMELINE_FILE} extras[(t + offset) mod "
                                 "period, " + str(i) + "], features.py PassTimeline.extras(t))"})
    if feature_set == "rich":
        for name, how in RICH_FEATURES:
            cols.append({"name": name, "unit": "1", "range": [0.0, 1.0], "computed": how + " (H = R_L - R_P)"})
    return cols


def _timeline_spec(opts, tl) -> dict | None:
    if tl.uniform:
        return None
    from dtlab.envs import variants

    return {"file": TIMELINE_FILE, "period": tl.T, "n_context": int(tl.n_context), "extra_names": list(tl.extra_names),
            "offset": 0, "variant": variants.of(opts).summary,
            "row": "step t of a pass (t = 0 at its first image) reads row (t + offset) mod period: recharge (SOC gained "
                   "in that step), context (of the Q-table and MPC's terminal value), extras (features after the 13)",
            "reader": "features.py PassTimeline.load('timeline.npz')"}


def _n_window(cells: dict) -> int:
    """Blocks of the cells' class window (features.py ``FeatureExtractor.n_window``)."""
    return -(-(int(cells["ahead"]) + 1) // int(cells["window_block"]))


def _window_columns(cells: dict) -> list[dict]:
    """The columns a window model (the slew BC with ``slew_window``) reads after the features."""
    P, nW, k = len(cells["cells"]), _n_window(cells), int(cells["window_block"])
    cols = [{"name": f"cell{q}", "unit": "1", "range": [0.0, 1.0], "computed": f"1 if the boresight points at cell {q}"}
            for q in range(P)]
    for b in range(nW):
        steps = f"t+{b * k} .. t+{min((b + 1) * k - 1, int(cells['ahead']))}"
        for c in (1, 2):
            cols += [{"name": f"window{b}_class{c}_cell{q}", "unit": "1", "range": [0.0, 1.0],
                      "computed": f"1 if the best class in cell {q}'s footprint over steps {steps} is {c} "
                                  "(features.py cell_window)"} for q in range(P)]
    return cols


def _cell_columns(capacity: int, M: int) -> list[dict]:
    """The columns of a pointing-cell variant's ``features`` (the slew world's)."""
    cols = [{"name": "soc", "unit": "fraction of capacity", "range": [0.0, 1.0],
             "computed": f"float32(SOC) / float32({capacity}) (SOC in percent, an integer)"},
            {"name": "cell_u", "unit": "1", "range": [-1.0, 1.0], "computed": "float32(u) / cell_scale[0] of the boresight's cell"},
            {"name": "cell_v", "unit": "1", "range": [-1.0, 1.0], "computed": "float32(v) / cell_scale[1]"}]
    cols += [{"name": name, "unit": "1", "range": [0.0, 1.0], "computed": how} for name, how in SCENE_FEATURES]
    for what in ("now", "ahead"):
        when = ("at this step" if what == "now" else "within the next cells.ahead steps (t+1 .. t+ahead)")
        cols += [{"name": f"move{m}_{what}", "unit": "1", "range": [0.0, 1.0],
                  "computed": f"(best class {when} in the footprint of the cell move {m} leads to + 1) / 3; 0: off the grid "
                              "or only no data"} for m in range(M)]
    return cols


OBSERVATION_COLUMNS = [
    ("value_left", "the value a sample would earn now / the top class reward: with crosslink what remains of the best "
                   "pixel in the primary disk (pixels the others sampled count revisit_value times), without it the base "
                   "best reward; 0 when nothing is in reach (features.py Crosslink.value)"),
    ("lag", "this satellite's lag / the formation's largest lag (1 when all are 0)"),
    ("offset", "this satellite's cross-track offset / (scene_width // 2)"),
]


def _formation_spec(data: dict, scene_width: int) -> dict:
    return {**{k: v for k, v in data.items() if k != "kind"}, "scene_width": int(scene_width),
            "track_col": "satellite i's ground track is scene column scene_width // 2 + offsets[i]; at its local step t "
                         "(global step t + lags[i]) it is over scene row t",
            "messages": "each satellite sends the scene pixel (row, col) its sample took (features.py Crosslink.take); "
                        "the others receive it with Crosslink.mark; within a global step the satellites act in index "
                        "order (a message of a lower index counts for the take of a higher one in the same step, not "
                        "for that step's observation)",
            "reader": "features.py Crosslink(spec, satellite=i), beside FeatureExtractor(spec) on satellite i's own images"}


def _formation_policy_spec(spec: dict, capacity: int, rich: bool = False) -> None:
    cols = [{"name": "soc", "unit": "fraction of capacity", "range": [0.0, 1.0],
             "computed": f"float32(SOC) / float32({capacity}) (SOC in percent, an integer)"}]
    cols += [{"name": name, "unit": "1", "range": [0.0, 1.0], "computed": how + " (its own track)"}
             for name, how in SCENE_FEATURES]
    cols += [{"name": name, "unit": "1", "range": [-1.0, 1.0], "computed": how} for name, how in OBSERVATION_COLUMNS]
    call = "Crosslink(spec, i).observation(ex, soc)"
    if rich:  # the actor reads the rich look-ahead columns of its own track after the observation
        cols += [{"name": name, "unit": "1", "range": [0.0, 1.0], "computed": how + " (H = R_L - R_P; its own track)"}
                 for name, how in RICH_FEATURES]
        call += ", then ex.rich() appended"
    spec["inputs"] = [{"name": "x", "dtype": "float32", "shape": [None, len(cols)], "columns": cols,
                       "feature_set": "rich" if rich else "default", "extractor_call": call}]
    spec["outputs"] = [{"name": "logits", "dtype": "float32", "shape": [None, 2], "meaning": "logits of off, sample"}]
    spec["action"] = {"0": "off", "1": "sample", "rule": "sample iff SOC >= min_soc and logits[1] > logits[0] (ties: off)",
                      "after_a_sample": "send Crosslink.take(ex)'s (row, col) to the other satellites"}


def _cells_spec(cells: dict) -> dict:
    P, M = len(cells["cells"]), len(cells["moves"])
    return {"file": CELLS_FILE, "n_cells": P, "n_moves": M, "n_actions": 2 * M, "center": int(cells["center"]),
            "hold": int(cells["hold"]), "slew_cost": int(cells["slew_cost"]), "ahead": int(cells["ahead"]),
            "window_block": int(cells["window_block"]),
            "state": "the boresight's cell index p (0 .. n_cells - 1); a pass starts at center",
            "action": "code = move * 2 + sample: move m = moves[m] (du, dv) leads from cell p to move_target[p, m] (-1: off "
                      "the grid, holds) and costs slew_cost * move_dist[m] SOC; sample = 1 samples at the new cell",
            "after_each_step": "cell = features.py next_cell(cell, action, soc) (the move's target, or cell when the move "
                               "cannot be paid or leaves the grid)",
            "reader": "features.py PointingCells.load('cells.npz'), then FeatureExtractor(spec, cells)"}


def _cell_policy_spec(spec: dict, method: str, planner, cells: dict, capacity: int) -> None:
    """``inputs``, ``outputs`` and ``action`` of a policy in a pointing-cell variant."""
    M = len(cells["moves"])
    mask = "features.py action_mask(soc, cell)"
    if method == "qlearning" and getattr(planner, "state", None) == "direction":
        spec["inputs"] = [{"name": "dstate", "dtype": "int64", "shape": [], "range": [0, len(planner.policy) - 1],
                           "computed": "SOC * Z + ((m_now * 4 + k_now + 1) * M + m_ahead) * 4 + k_ahead + 1, Z = 16 M^2 "
                                       "(features.py direction_state(soc, cell, order, toward, dist), the last three "
                                       "from policy.npz)"},
                          {"name": "cell", "dtype": "int64", "shape": [], "range": [0, len(cells["cells"]) - 1],
                           "computed": "where the boresight points"}]
        spec["outputs"] = [{"name": "policy", "dtype": "int8", "shape": list(planner.policy.shape),
                            "meaning": "action code (move * 2 + sample) per state and cell"}]
        spec["action"] = {"code": "move * 2 + sample", "rule": "policy_numpy.qtable_cell_action(policy, dstate, cell)"}
        return
    if method in ("qlearning", "qlearning_egreedy"):
        spec["inputs"] = [{"name": "qstate", "dtype": "int64", "shape": [], "range": [0, len(planner.policy) - 1],
                           "computed": "(the 6 presence bits * (capacity + 1) + SOC) * n_cells + cell (features.py "
                                       "qstate(soc, cell=cell))"}]
        spec["outputs"] = [{"name": "policy", "dtype": "int8", "shape": [len(planner.policy)],
                            "meaning": "action code per state (move * 2 + sample)"}]
        spec["action"] = {"code": "move * 2 + sample", "rule": "policy_numpy.qtable_action(policy, qstate)"}
        return
    if getattr(planner, "window", False):
        cols = _cell_columns(capacity, M) + _window_columns(cells)
        spec["inputs"] = [{"name": "x", "dtype": "float32", "shape": [None, len(cols)], "feature_set": "window",
                           "columns": cols, "extractor_call": "features(soc, 'window', cell=cell)"}]
    else:
        spec["inputs"] = [{"name": "x", "dtype": "float32", "shape": [None, 15 + 2 * M], "feature_set": "default",
                           "columns": _cell_columns(capacity, M), "extractor_call": "features(soc, cell=cell)"}]
    if method == "bc":
        spec["outputs"] = [{"name": "logits", "dtype": "float32", "shape": [None, 2 * M], "meaning": "logit of each action code"}]
        rule = (f"stochastic: policy_numpy.sample_masked(logits[0], {mask}, policy_numpy.bc_uniforms(eval_seed, pass_seed, "
                "T)[t])" if planner.stochastic else f"policy_numpy.masked_argmax(logits[0], {mask})")
        spec["action"] = {"code": "move * 2 + sample", "rule": rule, "stochastic": bool(planner.stochastic),
                          "eval_seed": int(planner.eval_seed)}
    else:
        spec["outputs"] = [{"name": "scores", "dtype": "float32", "shape": [None, 2 * M],
                            "meaning": "Q-values (DQN) or logits (PPO) of each action code"}]
        spec["action"] = {"code": "move * 2 + sample", "rule": f"policy_numpy.masked_argmax(scores[0], {mask}) (ties: the "
                                                               "lowest code)"}


def _spec(method: str, planner, fmt: str, model_path: Path, battery, geometry, commit: str | None, opts, tl,
          cells: dict | None = None, formation: dict | None = None) -> dict:
    from dtlab.envs.scenarios import SCENARIOS

    b = battery
    xs = tuple(tl.extra_names)
    ext = ", timeline.extras(t)" if xs else ""
    spec: dict[str, Any] = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "method": method, "runtime": fmt,
        "variant": opts.variant, "variant_options": opts.as_dict(), "timeline": _timeline_spec(opts, tl),
        "dtlab": {"version": _version(), "commit": commit},
        "battery": {"capacity": b.capacity, "sample_cost": b.sample_cost, "recharge": b.recharge, "min_soc": b.min_soc,
                    "start_soc": b.start_soc},
        "geometry": {"lookahead_radius": int(geometry.lookahead_radius), "primary_radius": int(geometry.primary_radius),
                     "width": 2 * int(geometry.lookahead_radius) + 1},
        "rewards": [int(r) for r in SCENARIOS["cloud"].rewards],  # of classes 0, 1, 2 (both scenarios)
        "source_model": {"path": str(model_path.resolve()), "sha256": sha256_file(model_path),
                         "meta": getattr(planner, "meta", {})},
        "observation": {"lookahead": {"shape": [int(geometry.lookahead_radius) + 1, 2 * int(geometry.lookahead_radius) + 1],
                                      "dtype": "uint8", "meaning": "the lookahead image of the step: row dt = 0 .. R_L ahead "
                                      "of nadir, column dj = -R_L .. R_L from the ground track; 0 low, 1 medium, 2 high, "
                                      "255 no data (outside the view disk or the scene)"},
                        "soc": "integer percent, 0 .. capacity"},
        "extractor": "features.py: FeatureExtractor(spec); per step .step(lookahead), then .features(soc) / .qstate(soc) "
                     "/ .pooled(block) / .rewards_ahead(H); .reset() at the start of a pass",
        "cells": None if cells is None else _cells_spec(cells),
        "formation": formation,
    }
    if formation is not None:
        spec["extractor"] = ("features.py: per satellite i, FeatureExtractor(spec) on its own lookahead images and "
                             "Crosslink(spec, i); per step .step(lookahead), .mark(row, col) for each message received, "
                             "then Crosslink.observation(ex, soc); after a sample, send Crosslink.take(ex)")
        _formation_policy_spec(spec, b.capacity, rich=planner.arch.get("features") == "rich")
    elif cells is not None:
        spec["extractor"] = ("features.py: FeatureExtractor(spec, PointingCells.load('cells.npz')); per step .step(lookahead), "
                             "then .features(soc, cell=cell) / .qstate(soc, cell=cell) and .action_mask(soc, cell); after "
                             "acting, cell = .next_cell(cell, action, soc); .reset() and cell = cells.center at a pass's start")
        _cell_policy_spec(spec, method, planner, cells, b.capacity)
    elif method in NETWORK_METHODS:
        if method == "bc":
            from dtlab.envs.features import n_features

            fs = "rich" if planner.features == "rich" else "default"  # presence reads columns of the default vector
            spec["inputs"] = [{"name": "x", "dtype": "float32", "shape": [None, n_features(fs) + len(xs)],
                               "feature_set": fs, "columns": _feature_columns(fs, b.capacity, xs),
                               "extractor_call": f"features(soc, '{fs}'{ext})",
                               "note": f"the network reads the columns of its feature set {planner.features!r}"}]
            spec["outputs"] = [{"name": "logit", "dtype": "float32", "shape": [None], "meaning": "log-odds of sampling"}]
            spec["action"] = {"0": "off", "1": "sample",
                              "rule": ("stochastic: sample iff logit > policy_numpy.bc_thresholds(eval_seed, pass_seed, T)[t]"
                                       if planner.stochastic else "sample iff logit >= 0"),
                              "stochastic": bool(planner.stochastic), "eval_seed": int(planner.eval_seed),
                              "note": "the battery rule turns a sample below min_soc into off"}
        elif planner.arch["input"] == "features":
            fs = planner.arch.get("features", "default")
            spec["inputs"] = [{"name": "x", "dtype": "float32", "shape": [None, int(planner.arch["n_features"])],
                               "feature_set": fs, "columns": _feature_columns(fs, b.capacity, xs),
                               "extractor_call": f"features(soc, '{fs}'{ext})"}]
            spec["outputs"] = [{"name": "scores", "dtype": "float32", "shape": [None, 2],
                                "meaning": "Q-values (DQN) or logits (PPO) of off, sample"}]
            spec["action"] = {"0": "off", "1": "sample", "rule": "sample iff SOC >= min_soc and scores[1] > scores[0] (ties: off)"}
        else:
            block = [int(x) for x in planner.arch["block"]]
            spec["inputs"] = [{"name": "soc", "dtype": "float32", "shape": [None, 1], "unit": "fraction of capacity",
                               "range": [0.0, 1.0], "computed": f"float32(SOC) / float32({b.capacity})"},
                              {"name": "pooled", "dtype": "uint8", "shape": [None, *planner.arch["pooled"]],
                               "computed": f"per-class pixel counts of the lookahead image on blocks of {block} pixels",
                               "extractor_call": f"pooled({tuple(block)})", "block": block}]
            spec["outputs"] = [{"name": "scores", "dtype": "float32", "shape": [None, 2], "meaning": "Q-values or logits"}]
            spec["action"] = {"0": "off", "1": "sample", "rule": "sample iff SOC >= min_soc and scores[1] > scores[0] (ties: off)"}
    elif method in ("qlearning", "qlearning_egreedy"):
        nc = int(tl.n_context)
        how = ("SOC * 64 + the 6 presence bits (features.py qstate(soc))" if nc == 1 else
               f"(SOC * {nc} + context) * 64 + the 6 presence bits (features.py qstate(soc, timeline.context(t), {nc}))")
        spec["inputs"] = [{"name": "qstate", "dtype": "int64", "shape": [], "computed": how,
                           "range": [0, len(planner.policy) - 1]}]
        spec["outputs"] = [{"name": "policy", "dtype": "int8", "shape": [len(planner.policy)], "meaning": "action per state"}]
        spec["action"] = {"0": "off", "1": "sample", "rule": "policy_numpy.qtable_action(policy, qstate)",
                          "unvisited": planner.unvisited}
    else:  # mpc
        spec["inputs"] = [{"name": "rewards", "dtype": "int64", "shape": [int(planner.horizon)],
                           "computed": "features.py rewards_ahead(H): what a sample earns at t .. t+H-1 (-1: nothing)"},
                          {"name": "steps_left", "dtype": "int64", "shape": [], "computed": "steps of the pass from t on"}]
        H = int(planner.horizon)
        if tl.uniform:
            spec["outputs"] = [{"name": "g", "dtype": "float64", "shape": [b.n_soc], "meaning": "terminal value of SOC"}]
            rule = "policy_numpy.mpc_action(rewards, soc, steps_left, g, capacity, sample_cost, recharge, min_soc)"
        else:
            spec["inputs"] += [{"name": "recharge", "dtype": "int64", "shape": [H],
                                "computed": "timeline.recharge_ahead(t, H): the recharge of steps t .. t+H-1"},
                               {"name": "end_context", "dtype": "int64", "shape": [],
                                "computed": "timeline.context(t + H): the context at the window's end"}]
            spec["outputs"] = [{"name": "g", "dtype": "float64", "shape": [int(tl.n_context), b.n_soc],
                                "meaning": "terminal value of SOC, one row per timeline context"}]
            rule = ("policy_numpy.mpc_action(rewards, soc, steps_left, g, capacity, sample_cost, recharge, min_soc, "
                    "end_context)")
        spec["action"] = {"0": "off", "1": "sample", "horizon": H, "rule": rule}
    return spec


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("dtlab")
    except metadata.PackageNotFoundError:
        return "unknown"


# ----------------------------------------------------------------------------------------------
# export
# ----------------------------------------------------------------------------------------------
def export_model(model_path: str | Path, out: str | Path, fmt: str, *, force: bool = False, battery=None, geometry=None,
                 variant=None, commit: str | None = None, scene_width: int | None = None) -> Path:
    """Export the dtlab model file ``model_path`` into the folder ``out`` (module docstring).

    ``fmt``: ``onnx`` | ``torchscript`` for the networks, ``npz`` for the tables (Q-learning,
    MPC). ``out`` must be new or empty unless ``force``. ``variant``: the variant (its options)
    the model was trained in (default: the base problem). ``commit``: the dtlab checkout's commit
    for the spec (the CLI passes it). ``scene_width``: a formation's scene width in pixels (its
    tracks' columns and the offset input): the model's own record when it has one (``ExportError``
    when ``scene_width`` says otherwise), else ``scene_width``, else the benchmark's 201. Returns ``out/spec.json``.
    """
    from dtlab.envs import variants
    from dtlab.envs.battery import Battery
    from dtlab.envs.files import atomic_write_bytes, atomic_write_text
    from dtlab.envs.geometry import Geometry

    if fmt not in FORMATS:
        raise ExportError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    model_path = Path(model_path)
    battery = battery or Battery()
    opts = variants.coerce(variant)
    tl = export_timeline(opts, battery)
    method, planner = load_source(model_path, opts, battery, tl, geometry)
    data = export_data(opts, geometry)
    cells = _cells_of(data)
    formation = None
    if data is not None and data["kind"] == "formation":
        from dtlab.envs.synthetic import SWATH_WIDTH

        trained = planner.arch.get("scene_width")  # recorded by models trained since the formation export
        if trained is not None and scene_width is not None and int(trained) != int(scene_width):
            raise ExportError(f"{model_path}: trained on scenes {trained} px wide, the config's benchmark is {scene_width} "
                              "px wide (the offset input and the tracks' columns depend on it)")
        W = int(trained if trained is not None else SWATH_WIDTH if scene_width is None else scene_width)
        opts.check_scene_width(W, "scenes of the benchmark")
        formation = _formation_spec(data, W)
    table = method in TABLE_METHODS
    if table and fmt != "npz":
        raise ExportError(f"{model_path}: a {method} model is a table: export it with --format npz")
    if not table and fmt == "npz":
        raise ExportError(f"{model_path}: a {method} model is a network: export it with --format onnx or torchscript")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ExportError(f"{out}: exists and is not a folder (--out names the export folder)")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise ExportError(f"{out}: exists and is not empty (pass --force to replace its export)")
        for name in (*POLICY_FILES.values(), *SOURCES, TIMELINE_FILE, CELLS_FILE, "spec.json"):
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    geometry = geometry or Geometry()
    _check_battery(method, planner, battery, model_path)
    policy = out / POLICY_FILES[fmt]
    if table:
        import io

        buf = io.BytesIO()
        if method == "mpc":
            g = planner.g[0] if tl.uniform else planner.g  # one row per timeline context
            np.savez(buf, g=np.asarray(g, dtype=np.float64), horizon=np.asarray(int(planner.horizon)))
        else:
            extra = {}
            if getattr(planner, "state", None) == "direction":  # what features.py direction_state reads
                extra = {"order": np.asarray(planner.order, np.int64), "toward": np.asarray(planner.toward, np.int64),
                         "dist": np.asarray(planner.dist, np.int64)}
            np.savez(buf, policy=np.asarray(planner.policy, dtype=np.int8), Q=planner.Q,
                     N=planner.N if hasattr(planner, "N") else planner.counts, **extra)
        atomic_write_bytes(policy, buf.getvalue())
    else:
        atomic_write_bytes(policy, _network_bytes(method, planner, fmt, cells))
    here = Path(__file__).resolve().parent
    for name, src in SOURCES.items():
        atomic_write_bytes(out / name, (here / src).read_bytes())
    names = [policy.name, *SOURCES]
    if not tl.uniform:
        import io

        buf = io.BytesIO()
        np.savez(buf, recharge=tl.recharge.astype(np.int64), context=tl.context.astype(np.int64),
                 extras=np.asarray(tl.extras, dtype=np.float32), n_context=np.asarray(int(tl.n_context)))
        atomic_write_bytes(out / TIMELINE_FILE, buf.getvalue())
        names.append(TIMELINE_FILE)
    if cells is not None:
        import io

        buf = io.BytesIO()
        np.savez(buf, **{k: np.asarray(v) for k, v in cells.items()})
        atomic_write_bytes(out / CELLS_FILE, buf.getvalue())
        names.append(CELLS_FILE)
    spec = _spec(method, planner, fmt, model_path, battery, geometry, commit, opts, tl, cells, formation)
    spec["files"] = {name: sha256_file(out / name) for name in names}
    spec["policy_file"] = policy.name
    path = out / "spec.json"
    atomic_write_text(path, json.dumps(spec, indent=2, default=str) + "\n")
    return path


def _need(module: str) -> None:
    """``ExportError`` naming the extra when an optional package is missing."""
    if importlib.util.find_spec(module) is None:
        raise ExportError(f"this needs the {module} package: pip install 'dtlab[export]' (onnx and onnxruntime)")


def _check_battery(method, planner, battery, path) -> None:
    cap = getattr(planner, "capacity", None)
    if cap is None and hasattr(planner, "battery"):
        cap = planner.battery.capacity
    if cap is not None and int(cap) != battery.capacity:
        raise ExportError(f"{path}: the {method} model was trained for capacity {cap}, the config's battery has {battery.capacity}")


def _network_bytes(method: str, planner, fmt: str, cells: dict | None = None) -> bytes:
    import io
    import warnings

    import torch

    if fmt == "onnx":
        _need("onnx")
    module, example, names, outs = _network_module(method, planner, cells, fused=fmt == "onnx")
    buf = io.BytesIO()
    with torch.no_grad():
        if fmt == "torchscript":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                traced = torch.jit.trace(module, example, check_trace=False)
                torch.jit.save(traced, buf)
        else:
            dyn = {n: {0: "batch"} for n in (*names, *outs)}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # torch's note that this is its TorchScript-based exporter
                torch.onnx.export(module, example, buf, input_names=names, output_names=outs, dynamic_axes=dyn,
                                  opset_version=17, dynamo=False)
    data = buf.getvalue()
    if fmt == "onnx":
        import onnx

        onnx.checker.check_model(onnx.load_from_string(data), full_check=True)
    return data


# ----------------------------------------------------------------------------------------------
# loading an export (for --check and bench)
# ----------------------------------------------------------------------------------------------
def _load_source_module(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@dataclass
class ExportedPolicy:
    """An export folder, loaded: its spec, its runtime and its numpy modules."""

    folder: Path
    spec: dict
    run: Any = None  # (inputs dict of arrays) -> output array (networks)
    tables: dict = field(default_factory=dict)
    features: Any = None  # the folder's features.py module
    numpy_policy: Any = None  # its policy_numpy.py module
    timeline: Any = None  # features.py PassTimeline of the pass (the battery's constant recharge without a timeline file)
    cells: Any = None  # features.py PointingCells (variants with pointing cells), else None
    qpolicy: Any = None  # a Q-table export's (n_states,) int8 actions (the Q-state's lookup), else None

    @property
    def method(self) -> str:
        return self.spec["method"]

    @property
    def formation(self) -> dict | None:
        """The spec's formation section (one satellite's policy of a formation), else ``None``."""
        return self.spec.get("formation")

    def extractor(self, compiled: bool = False):
        """features.py ``FeatureExtractor`` of this export (``compiled``: its numba step)."""
        return self.features.FeatureExtractor(self.spec, self.cells, compiled=compiled)

    def crosslink(self, satellite: int):
        """features.py ``Crosslink`` of satellite ``satellite`` (formation exports)."""
        return self.features.Crosslink(self.spec, satellite)

    def _inputs(self, ex, soc: int, steps_left: int, cell: int | None = None, link=None) -> dict:
        """:meth:`decide`'s policy inputs at one step of one pass (not a Q-table's), from extractor
        ``ex`` (already stepped with the step's lookahead image: its step ``ex.t`` reads the
        timeline), the SOC (percent) and, with pointing cells, the boresight's ``cell``; in a
        formation, the satellite's :meth:`crosslink` ``link`` (with the messages received so far)."""
        b, m, tl, t = self.spec["battery"], self.method, self.timeline, ex.t
        if self.formation is not None:
            x = link.observation(ex, soc)
            if self.spec["inputs"][0].get("feature_set") == "rich":
                x = np.concatenate([x, ex.rich()])
            return {"x": x[None, :], "soc_level": soc}
        if self.cells is not None:
            if self.spec["inputs"][0]["name"] == "dstate":
                tb = self.tables
                return {"dstate": ex.direction_state(soc, cell, tb["order"], tb["toward"], tb["dist"]), "cell": cell}
            fs = self.spec["inputs"][0].get("feature_set") or "default"
            return {"x": ex.features(soc, fs, cell=cell)[None, :], "mask": ex.action_mask(soc, cell), "soc_level": soc}
        if m == "mpc":
            H = int(self.tables["horizon"])
            return {"rewards": ex.rewards_ahead(H), "soc": soc, "steps_left": steps_left,
                    "recharge": tl.recharge_ahead(t, H), "end_context": tl.context(t + H)}
        inp = self.spec["inputs"]
        if inp[0]["name"] == "x":
            fs = inp[0].get("feature_set") or ("rich" if inp[0]["shape"][1] == 18 else "default")  # older specs: by width
            return {"x": ex.features(soc, fs, tl.extras(t) if tl.n_extras else None)[None, :], "soc_level": soc}
        soc_in = np.array([[np.float32(soc) / np.float32(b["capacity"])]], dtype=np.float32)
        return {"soc": soc_in, "pooled": ex.pooled(tuple(inp[1]["block"]))[None], "soc_level": soc}

    def decide(self, ex, soc: int, steps_left: int, t: int = 0, cell: int | None = None, link=None, thresholds=None) -> int:
        """The action of one step (0 off, 1 sample; with pointing cells the code ``move * 2 +
        sample``) from extractor ``ex`` (already stepped with the step's lookahead image), the SOC
        (percent), the steps left in the pass, the boresight's ``cell`` (pointing cells), the
        satellite's :meth:`crosslink` ``link`` (formations) and a stochastic BC policy's per-step
        draws ``thresholds`` (:func:`bc_thresholds` or, with pointing cells, :func:`bc_uniforms`),
        indexed by ``t``. What ``--check`` replays and the bench times. A Q-table looks its state
        up directly; everything else goes through :meth:`_inputs` and :meth:`_act`."""
        q = self.qpolicy
        if q is not None:
            if cell is not None:
                return self.numpy_policy.qtable_action(q, ex.qstate(soc, cell=cell))
            tl = self.timeline
            return self.numpy_policy.qtable_action(q, ex.qstate(soc) if tl.n_context == 1 else
                                                   ex.qstate(soc, tl.context(t), tl.n_context))
        return self._act(self._inputs(ex, soc, steps_left, cell, link), t, thresholds)

    def _act(self, feed: dict, t: int = 0, thresholds=None) -> int:
        """:meth:`decide`'s action for :meth:`_inputs`' ``feed`` (every method but a Q-table's)."""
        m = self.spec["method"]
        if "dstate" in feed:
            return self.numpy_policy.qtable_cell_action(self.tables["policy"], feed["dstate"], feed["cell"])
        if self.cells is not None:
            z = self.run(feed)[0]
            if m == "bc" and self.spec["action"]["stochastic"]:
                return self.numpy_policy.sample_masked(z, feed["mask"], float(thresholds[t]))
            return self.numpy_policy.masked_argmax(z, feed["mask"])
        if m == "mpc":
            b = self.spec["battery"]
            return self.numpy_policy.mpc_action(feed["rewards"], feed["soc"], feed["steps_left"], self.tables["g"],
                                                b["capacity"], b["sample_cost"], feed["recharge"], b["min_soc"],
                                                feed["end_context"])
        o = self.run(feed)
        if m == "bc":
            z = float(o[0])
            return int(z > float(thresholds[t])) if self.spec["action"]["stochastic"] else int(z >= 0)
        o = o[0].tolist()
        return int(feed["soc_level"] >= self.spec["battery"]["min_soc"] and o[1] > o[0])


def load_export(folder: str | Path, threads: int = 1) -> ExportedPolicy:
    """Read an export folder; ``ExportError`` when its spec does not match its files (a hash, a
    missing file, another format), before any policy file is loaded."""
    folder = Path(folder)
    spec_path = folder / "spec.json"
    if not spec_path.is_file():
        raise ExportError(f"{folder}: no spec.json (not a dtlab export folder)")
    try:
        spec = json.loads(spec_path.read_text())
        if not isinstance(spec, dict):
            raise ValueError
    except (OSError, ValueError):
        raise ExportError(f"{spec_path}: not a readable spec (JSON object)") from None
    if spec.get("format") != FORMAT or spec.get("format_version") != FORMAT_VERSION:
        raise ExportError(f"{spec_path}: not a {FORMAT} spec of version {FORMAT_VERSION}")
    fmt, method = spec.get("runtime"), spec.get("method")
    if fmt not in FORMATS or method not in EXPORTABLE or spec.get("policy_file") != POLICY_FILES[fmt]:
        raise ExportError(f"{spec_path}: its runtime {fmt!r}, method {method!r} or policy file do not fit together")
    files = spec.get("files")
    timeline = spec.get("timeline")
    if timeline is not None and not (isinstance(timeline, dict) and timeline.get("file") == TIMELINE_FILE):
        raise ExportError(f"{spec_path}: its timeline section does not name {TIMELINE_FILE}")
    cells = spec.get("cells")
    if cells is not None and not (isinstance(cells, dict) and cells.get("file") == CELLS_FILE):
        raise ExportError(f"{spec_path}: its cells section does not name {CELLS_FILE}")
    want = {POLICY_FILES[fmt], *SOURCES} | ({TIMELINE_FILE} if timeline else set()) | ({CELLS_FILE} if cells else set())
    if not isinstance(files, dict) or set(files) != want:
        raise ExportError(f"{spec_path}: its file list does not match an export of {fmt}")
    for name, digest in files.items():
        p = folder / name
        if not p.is_file():
            raise ExportError(f"{folder}: {name} is missing")
        if sha256_file(p) != digest:
            raise ExportError(f"{p}: its SHA-256 does not match spec.json (changed after the export); re-export it")
    pol = ExportedPolicy(folder, spec)
    pol.features = _load_source_module(folder / "features.py", f"_dtlab_export_features_{id(pol)}")
    pol.numpy_policy = _load_source_module(folder / "policy_numpy.py", f"_dtlab_export_policy_{id(pol)}")
    try:
        if timeline:
            pol.timeline = pol.features.PassTimeline.load(folder / TIMELINE_FILE, int(timeline["n_context"]),
                                                          int(timeline.get("offset", 0)))
        else:
            pol.timeline = pol.features.PassTimeline.constant(int(spec["battery"]["recharge"]))
        if spec.get("formation") is not None:
            pol.features.Crosslink(spec, 0)  # a formation section that cannot be read is refused here
        if cells:
            pol.cells = pol.features.PointingCells.load(folder / CELLS_FILE)
            if pol.cells.n_actions != int(cells["n_actions"]) or pol.cells.n_cells != int(cells["n_cells"]):
                raise ValueError(f"{CELLS_FILE} holds {pol.cells.n_cells} cells / {pol.cells.n_actions} actions, the spec "
                                 f"{cells['n_cells']} / {cells['n_actions']}")
    except (KeyError, TypeError, ValueError, OSError) as exc:
        raise ExportError(f"{spec_path}: its timeline, cells, formation (or battery) cannot be read ({exc!r})") from None
    policy = folder / POLICY_FILES[fmt]
    if fmt == "npz":
        from dtlab.envs.files import read_npz

        z = read_npz(policy, "exported policy")
        pol.tables = {k: z[k] for k in z.files} if hasattr(z, "files") else dict(z)
        if pol.method in ("qlearning", "qlearning_egreedy") and spec["inputs"][0]["name"] == "qstate" \
                and spec.get("formation") is None:
            pol.qpolicy = pol.tables["policy"]
    elif fmt == "onnx":
        _need("onnxruntime")
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        sess = ort.InferenceSession(str(policy), so, providers=["CPUExecutionProvider"])
        pol.run = _onnx_runner(sess, spec)
    else:
        import torch

        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # torch 2.13 steers to torch.export; TorchScript is the asked format
            mod = torch.jit.load(str(policy), map_location="cpu")  # its hash was checked above
        mod.eval()

        names = [i["name"] for i in spec["inputs"]]

        def run(feed):
            with torch.no_grad():
                return mod(*[torch.from_numpy(np.ascontiguousarray(feed[n])) for n in names]).numpy()

        pol.run = run
    return pol


def _onnx_runner(sess, spec: dict):
    """``feed -> first output`` of an onnxruntime session. At batch 1 (one decision) the inputs and
    the output live in buffers bound to the session once (IOBinding): a call copies the inputs in
    and runs, about half the cost of ``session.run`` with its per-call dicts. Other batch sizes go
    through ``session.run``."""
    inputs = [(i["name"], np.dtype(i["dtype"]), [1, *i["shape"][1:]]) for i in spec["inputs"]]
    out = spec["outputs"][0]
    buf_in = {n: np.zeros(shape, dtype=dt) for n, dt, shape in inputs}
    buf_out = np.zeros([1, *out["shape"][1:]], dtype=np.dtype(out["dtype"]))
    binding = sess.io_binding()
    for n, dt, shape in inputs:
        binding.bind_input(n, "cpu", 0, dt, shape, buf_in[n].ctypes.data)
    binding.bind_output(out["name"], "cpu", 0, buf_out.dtype, list(buf_out.shape), buf_out.ctypes.data)
    pairs = [(n, buf_in[n]) for n, _, _ in inputs]
    run_bound, out_name = sess.run_with_iobinding, out["name"]

    def run(feed: dict) -> np.ndarray:
        for n, buf in pairs:
            a = feed[n]
            if a.shape != buf.shape:  # not one decision: the plain path
                return sess.run([out_name], {k: np.ascontiguousarray(feed[k]) for k, _ in pairs})[0]
            buf[...] = a
        run_bound(binding)
        return buf_out.copy()

    return run


# ----------------------------------------------------------------------------------------------
# replay (--check) and latency (bench --export)
# ----------------------------------------------------------------------------------------------
@dataclass
class DayCheck:
    name: str
    reward: int
    planner_reward: int
    steps: int
    mismatches: int
    first_mismatch: int | None


class _Differences:
    """Per day of a replay: how many steps differed from the planner, and the first of them."""

    def __init__(self, D: int):
        self.n = np.zeros(D, dtype=np.int64)
        self.first: list[int | None] = [None] * D

    def add(self, d: int, t: int, k: int = 1) -> None:
        """``k`` differences on day ``d`` at step ``t``."""
        if k:
            self.n[d] += k
            self.first[d] = t if self.first[d] is None else self.first[d]

    def rows(self, days, reward, ref, steps) -> list[DayCheck]:
        """One :class:`DayCheck` per day: the export's ``reward``, the planner's totals ``ref``."""
        return [DayCheck(d.name, int(reward[i]), int(round(ref[i].total_reward)), int(steps[i]), int(self.n[i]),
                         self.first[i]) for i, d in enumerate(days)]


def check_export(folder: "str | Path | ExportedPolicy", model_path: str | Path | None, days: Sequence, battery,
                 progress: bool = False) -> list[DayCheck]:
    """Replay the export of ``folder`` through the world on ``days``: each step the world's
    lookahead image and SOC go through the export's extractor and policy (its own runtime, batch
    1), the action steps the world; beside it, the Python planner of the source model (``model_path``,
    default: the one the spec names) acts on the world's observations of the same state. Returns
    one :class:`DayCheck` per day (totals and how many actions differ)."""
    from tqdm.auto import tqdm

    from dtlab.algos.evaluate import day_input, evaluate_days
    from dtlab.envs.make import make_world

    pol = folder if isinstance(folder, ExportedPolicy) else load_export(folder)
    folder = pol.folder
    src = Path(model_path or pol.spec["source_model"]["path"])
    if not src.is_file():
        raise ExportError(f"{folder}: the source model {src} is gone; pass --model")
    if sha256_file(src) != pol.spec["source_model"]["sha256"]:
        raise ExportError(f"{src}: not the model {folder} was exported from (SHA-256 differs)")
    b = pol.spec["battery"]
    opts = spec_variant(pol.spec, folder)
    method, planner = load_source(src, opts, battery, geometry=_spec_geometry(pol.spec))
    if method != pol.method:
        raise ExportError(f"{src}: a {method} model, the export holds {pol.method}")
    if (b["capacity"], b["min_soc"], b["sample_cost"], b["recharge"]) != (battery.capacity, battery.min_soc,
                                                                            battery.sample_cost, battery.recharge):
        raise ExportError(f"{folder}: exported for battery {b}, the config's is {battery.__dict__}")
    dis = [day_input(d, battery, i, with_scene=True, variant=opts) for i, d in enumerate(days)]
    for d in dis:
        if [int(r) for r in d.tables.rewards] != list(pol.spec["rewards"]):
            raise ExportError(f"day {d.name}: class rewards {d.tables.rewards.tolist()}, the export's features.py "
                              f"assumes {pol.spec['rewards']}")
    if pol.formation is not None:
        return _check_formation(pol, planner, dis, battery, opts, progress)
    with_cells = pol.cells is not None
    obs_keys = tuple(dict.fromkeys(("lookahead", "soc_level", *(("cell",) if with_cells else ()),
                                    *planner.required_observations())))
    world = make_world(_scenario(dis), len(dis), days=[(d.scene, d.tables) for d in dis], mode="eval",
                       observations=obs_keys, battery=battery, variant=opts)
    planner.bind(dis)
    D = len(dis)
    lengths = np.array([d.T for d in dis])
    exs = [pol.extractor() for _ in range(D)]
    for ex, L in zip(exs, lengths):
        ex.reset(day_steps=int(L))  # a pass knows where it ends (the rich columns and MPC's window stop there)
    thr = None
    if pol.method == "bc" and pol.spec["action"].get("stochastic"):
        draws = pol.numpy_policy.bc_uniforms if with_cells else pol.numpy_policy.bc_thresholds
        thr = [draws(pol.spec["action"]["eval_seed"], d.day_seed, d.T) for d in dis]
    cell = [pol.cells.center if with_cells else None] * D  # where the export's own loop points
    reward = np.zeros(D, dtype=np.int64)
    diff = _Differences(D)
    obs = world.reset()
    for t in tqdm(range(int(lengths.max())), desc="check", disable=not progress, leave=False):
        alive = t < lengths
        py = np.asarray(planner.act(obs)).astype(np.int64)
        act = np.zeros(D, dtype=np.int64)
        for i in np.flatnonzero(alive):
            ex = exs[i]
            ex.step(obs["lookahead"][i])
            soc = int(obs["soc_level"][i])
            lost = with_cells and cell[i] != int(obs["cell"][i])  # the export's loop points elsewhere than the world
            if lost:
                cell[i] = int(obs["cell"][i])
            act[i] = pol.decide(ex, soc, int(lengths[i] - t), t, cell[i], None, None if thr is None else thr[i])
            if with_cells:
                cell[i] = ex.next_cell(cell[i], int(act[i]), soc)
            diff.add(i, t, int(act[i] != py[i] or lost))
        out = world.step(act, active=alive)
        reward += np.rint(out["reward"][:, 0]).astype(np.int64) * alive
        obs = out
    ref = evaluate_days(planner, dis, battery, "check", variant=opts)
    return diff.rows(dis, reward, ref, lengths)


def _check_formation(pol: ExportedPolicy, planner, dis, battery, opts, progress: bool) -> list[DayCheck]:
    """:func:`check_export` of a formation's policy: every satellite of every day runs the export
    (its own extractor on its own lookahead images, its ``Crosslink`` fed the samples the others'
    exports took, in index order), beside the Python planner acting for the whole formation.
    Counted as differing: an action (at the satellite's active steps; outside its pass it reaches
    nothing), or a step where what the export's sample takes earns other than the world's reward.
    ``reward`` is the export's predicted total, ``planner_reward`` the planner's total alone."""
    from tqdm.auto import tqdm

    from dtlab.algos.evaluate import evaluate_days
    from dtlab.envs.make import make_world

    f = pol.formation
    widths = {int(d.scene.W) for d in dis}
    if widths != {int(f["scene_width"])}:
        raise ExportError(f"{pol.folder}: exported for scenes {f['scene_width']} px wide, the days are {sorted(widths)}")
    N, lags = int(f["n_satellites"]), [int(x) for x in f["lags"]]
    obs_keys = tuple(dict.fromkeys(("lookahead", "soc_level", *planner.required_observations())))
    world = make_world(_scenario(dis), len(dis), days=[(d.scene, d.tables) for d in dis], mode="eval",
                       observations=obs_keys, battery=battery, variant=opts)
    planner.bind(dis)
    D = len(dis)
    T = np.array([d.T for d in dis])
    steps = T + max(lags)
    exs = [[pol.extractor() for _ in range(N)] for _ in range(D)]
    links = [[pol.crosslink(i) for i in range(N)] for _ in range(D)]
    for d in range(D):
        for ex in exs[d]:
            ex.reset(day_steps=int(T[d]))
    min_soc = int(pol.spec["battery"]["min_soc"])
    reward = np.zeros(D, dtype=np.float64)
    diff = _Differences(D)
    obs = world.reset()
    for g in tqdm(range(int(steps.max())), desc="check", disable=not progress, leave=False):
        alive = g < steps
        py = np.asarray(planner.act(obs)).astype(np.int64).reshape(D, N)
        act = np.zeros((D, N), dtype=np.int64)
        earned = np.zeros((D, N))
        for d in np.flatnonzero(alive):
            on = [0 <= g - lags[i] < T[d] for i in range(N)]
            for i in range(N):  # every satellite's decision, from the messages of the steps before
                if on[i]:
                    exs[d][i].step(obs["lookahead"][d, i])
                    soc = int(obs["soc_level"][d, i])
                    act[d, i] = pol.decide(exs[d][i], soc, int(T[d]) - (g - lags[i]), g, link=links[d][i])
                else:
                    act[d, i] = py[d, i]  # off its pass: reaches nothing, spends nothing
            for i in range(N):  # the samples, in index order: each one's message counts for the later ones
                if on[i] and act[d, i] and int(obs["soc_level"][d, i]) >= min_soc:
                    took = links[d][i].take(exs[d][i])
                    if took is not None:
                        row, col, earned[d, i] = took
                        for j in range(N):
                            if j != i:
                                links[d][j].mark(row, col)
            diff.add(d, g, int(sum(on[i] and act[d, i] != py[d, i] for i in range(N))))
        out = world.step(act, active=alive)
        got = out["reward"][..., 0] * alive[:, None]
        off = (np.abs(got - earned.astype(np.float32)) > 0).any(axis=1) & alive
        for d in np.flatnonzero(off):
            diff.add(d, g)
        reward += earned.sum(axis=1)
        obs = out
    ref = evaluate_days(planner, dis, battery, "check", variant=opts)
    return diff.rows(dis, np.rint(reward), ref, steps)


def spec_variant(spec: dict, folder: Path):
    """The variant options an export's spec names."""
    from dtlab.envs import variants

    try:
        return variants.from_section({"name": spec.get("variant", "base"), **(spec.get("variant_options") or {})},
                                     str(folder / "spec.json"))
    except (TypeError, ValueError, KeyError) as exc:
        raise ExportError(f"{folder / 'spec.json'}: {str(exc).splitlines()[0]}") from None


def _spec_geometry(spec: dict):
    """The sensor geometry an export's spec names."""
    from dtlab.envs.geometry import Geometry

    g = spec.get("geometry") or {}
    return Geometry(primary_radius=int(g.get("primary_radius", 27)), lookahead_radius=int(g.get("lookahead_radius", 100)))


def _scenario(days) -> str:
    sc = getattr(days[0].scene, "scenario", None) if days else None
    return sc if sc in ("cloud", "storm") else "cloud"


def bench_export(folder: str | Path, day, battery, steps: int = 2000, seed: int = 0, rounds: int = 3) -> dict:
    """Per-decision latency of an export on one core at batch 1: the extractor's step and the
    policy, median and p99 over ``steps`` steps of ``day`` (µs), beside the Python planner's
    ``act`` on one row (the baseline, same run; a formation's planner acts for all its
    satellites in one call). A formation's export is timed as its first satellite, without messages.
    The extractor is the folder's numpy reference and, where numba is installed, its compiled step
    beside it (``compiled_*`` keys; ``rounds`` whole passes each, in turn, and they must act alike)."""
    import torch

    from dtlab.algos.evaluate import day_input
    from dtlab.envs.make import make_world

    pol = load_export(folder, threads=1)
    torch.set_num_threads(1)
    opts = spec_variant(pol.spec, Path(folder))
    di = day_input(day, battery, 0, with_scene=True, variant=opts)
    n = min(int(steps), di.T)
    with_cells = pol.cells is not None
    form = pol.formation
    extra = ("cell",) if with_cells else ("observation",) if form is not None else ()
    _, planner = load_source(pol.spec["source_model"]["path"], opts, battery, geometry=_spec_geometry(pol.spec))
    keys = ("lookahead", "soc_level", "day", "t", "features", "qstate", "action_mask", "soc", *extra,
            *planner.required_observations())
    world = make_world(_scenario([di]), 1, days=[(di.scene, di.tables)], mode="eval", observations=tuple(dict.fromkeys(keys)),
                       battery=battery, variant=opts)
    rng = np.random.default_rng(seed)
    frames, socs, raw = [], [], []
    o = world.reset()
    zero = np.zeros((1, int(form["n_satellites"])) if form is not None else 1, dtype=np.int64)
    lag0 = int(form["lags"][0]) if form is not None else 0
    for _ in range(lag0):  # the first satellite's pass starts at its lag
        o = world.step(zero)
    for _ in range(n):
        frames.append((o["lookahead"][0, 0] if form is not None else o["lookahead"][0]).copy())
        socs.append(int(rng.integers(0, battery.capacity + 1)))
        raw.append({k: v.copy() for k, v in o.items() if k not in ("done", "terminated", "truncated", "reward")})
        o = world.step(zero)
    exs = {"numpy": pol.extractor()}
    try:
        exs["compiled"] = pol.extractor(compiled=True)
    except ValueError:  # no numba: the reference alone
        pass
    draws = pol.numpy_policy.bc_uniforms if with_cells else pol.numpy_policy.bc_thresholds
    thr = draws(0, 0, n) if pol.method == "bc" else None
    own = {k: [f.copy() for f in frames] for k in exs}  # each extractor reads its images once, as a sensor's
    cells = [int(x["cell"][0]) for x in raw] if with_cells else [None] * n
    feat = {k: np.empty((rounds, n)) for k in exs}
    total = {k: np.empty((rounds, n)) for k in exs}
    acts = {k: np.empty((rounds, n), dtype=np.int64) for k in exs}
    for r in range(rounds):  # whole passes, the extractors in turn (one extractor's buffers in cache at a time)
        for k, ex in exs.items():
            ex.reset(day_steps=n)
            link = pol.crosslink(0) if form is not None else None
            images, f, tot, a = own[k], feat[k][r], total[k][r], acts[k][r]
            for t in range(n):
                cell = cells[t]
                t0 = time.perf_counter()
                ex.step(images[t])
                t1 = time.perf_counter()
                a[t] = pol.decide(ex, socs[t], n - t, t, cell, link, thr)
                t2 = time.perf_counter()
                f[t], tot[t] = t1 - t0, t2 - t0
    if len(exs) > 1 and not np.array_equal(acts["numpy"], acts["compiled"]):
        t = int(np.argmax((acts["numpy"] != acts["compiled"]).any(axis=0)))
        raise ExportError(f"{folder}: the compiled extractor's action differs from the numpy one's at step {t}")
    planner.bind([di])
    base = np.empty(n)
    for t in range(n):
        t0 = time.perf_counter()
        planner.act(raw[t])
        base[t] = time.perf_counter() - t0
    us = lambda a, q: float(np.percentile(a, q) * 1e6)  # noqa: E731
    r = {"method": pol.method, "runtime": pol.spec["runtime"], "steps": n,
         "decision_median_us": us(total["numpy"], 50), "decision_p99_us": us(total["numpy"], 99),
         "step_median_us": us(feat["numpy"], 50), "policy_median_us": us(total["numpy"] - feat["numpy"], 50),
         "planner_act_median_us": us(base, 50)}
    if "compiled" in exs:
        c, f = total["compiled"], feat["compiled"]
        r.update(compiled_decision_median_us=us(c, 50), compiled_decision_p99_us=us(c, 99),
                 compiled_step_median_us=us(f, 50), compiled_policy_median_us=us(c - f, 50))
    return r
