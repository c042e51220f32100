"""The onboard loop of docs/export.md: numpy, onnxruntime and the export folder, nothing else.
Usage: python export_loop.py EXPORT_DIR FRAMES.npy (one lookahead image per step); prints the actions."""
import json, sys  # noqa: E401
import numpy as np
import onnxruntime as ort

folder, frames = sys.argv[1], np.load(sys.argv[2])
spec = json.load(open(f"{folder}/spec.json"))
sys.path.insert(0, folder)
from features import FeatureExtractor  # noqa: E402  (the export's own numpy extractor)

bat, fs = spec["battery"], "rich" if spec["inputs"][0]["shape"][1] == 18 else "default"
policy = ort.InferenceSession(f"{folder}/policy.onnx", providers=["CPUExecutionProvider"])
ex, soc, actions = FeatureExtractor(spec), bat["start_soc"], []
ex.reset(day_steps=len(frames))  # the pass's length (the look-ahead columns stop at its end)
for image in frames:  # every step: the lookahead image -> features -> scores -> action
    ex.step(image)
    scores = policy.run(None, {"x": ex.features(soc, fs)[None]})[0][0]
    a = int(soc >= bat["min_soc"] and scores[1] > scores[0])
    took = a and ex.rewards_ahead(1)[0] > 0  # the radar samples only where there is data in reach
    soc = min(bat["capacity"], soc - bat["sample_cost"] * took + bat["recharge"])  # onboard: read the battery
    actions.append(a)
print(json.dumps(actions))
