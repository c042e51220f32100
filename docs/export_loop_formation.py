"""The onboard loops of a formation's export (docs/export.md), every satellite simulated in one
process: numpy, onnxruntime and the folder, nothing else. Each satellite runs its own extractor
and Crosslink; its messages (the pixels its samples take) reach the others within the step.
Usage: python export_loop_formation.py EXPORT_DIR FRAMES.npy SOCS.npy (per satellite and local
step: its lookahead image, and the SOC its battery reports); prints each satellite's actions and
what its samples earned."""
import json, sys  # noqa: E401
import numpy as np
import onnxruntime as ort

folder, frames, socs = sys.argv[1], np.load(sys.argv[2]), np.load(sys.argv[3])  # (N, T, 101, 201), (N, T)
spec = json.load(open(f"{folder}/spec.json"))
sys.path.insert(0, folder)
from features import Crosslink, FeatureExtractor  # noqa: E402

f, bat = spec["formation"], spec["battery"]
rich = spec["inputs"][0].get("feature_set") == "rich"
policy = ort.InferenceSession(f"{folder}/policy.onnx", providers=["CPUExecutionProvider"])
N, T = frames.shape[:2]
sats = [(FeatureExtractor(spec), Crosslink(spec, satellite=i)) for i in range(N)]
for ex, _ in sats:
    ex.reset(day_steps=T)
actions, earned = [[] for _ in range(N)], [0.0] * N
for g in range(T + max(f["lags"])):  # global steps; satellite i is over its row g - lags[i]
    on = [0 <= g - f["lags"][i] < T for i in range(N)]
    act = [0] * N
    for i, (ex, link) in enumerate(sats):  # every decision first: this step's messages are not in it
        if on[i]:
            t = g - f["lags"][i]
            ex.step(frames[i, t])
            x = link.observation(ex, int(socs[i, t]))
            if rich:  # an actor trained on the rich look-ahead columns reads them after the observation
                x = np.concatenate([x, ex.rich()])
            logits = policy.run(None, {"x": x[None]})[0][0]
            act[i] = int(socs[i, t] >= bat["min_soc"] and logits[1] > logits[0])
            actions[i].append(act[i])
    for i, (ex, link) in enumerate(sats):  # then the samples in index order, each one's message sent at once
        took = link.take(ex) if on[i] and act[i] else None
        if took is not None:
            row, col, value = took
            earned[i] += value
            for j, (_, other) in enumerate(sats):
                if j != i:
                    other.mark(row, col)
print(json.dumps({"actions": actions, "earned": earned}))
