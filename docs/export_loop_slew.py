"""The onboard loop of a slew export (docs/export.md): numpy, onnxruntime and the folder, nothing else.
Usage: python export_loop_slew.py EXPORT_DIR FRAMES.npy (one lookahead image per step); prints the action codes."""
import json, sys  # noqa: E401
import numpy as np
import onnxruntime as ort

folder, frames = sys.argv[1], np.load(sys.argv[2])
spec = json.load(open(f"{folder}/spec.json"))
sys.path.insert(0, folder)
from features import FeatureExtractor, PointingCells  # noqa: E402  (the export's own numpy extractor)
from policy_numpy import masked_argmax  # noqa: E402

bat, cells = spec["battery"], PointingCells.load(f"{folder}/cells.npz")
policy = ort.InferenceSession(f"{folder}/policy.onnx", providers=["CPUExecutionProvider"])
ex, soc, cell, codes = FeatureExtractor(spec, cells), bat["start_soc"], cells.center, []
ex.reset(day_steps=len(frames))
for image in frames:  # every step: image -> features and mask -> scores -> move and sample
    ex.step(image)
    scores = policy.run(None, {"x": ex.features(soc, spec["inputs"][0]["feature_set"], cell=cell)[None]})[0][0]
    code = masked_argmax(scores, ex.action_mask(soc, cell))  # an allowed code: its move is on the grid and paid
    cell = ex.next_cell(cell, code, soc)  # where the boresight points now
    took = code & 1 and ex.cell_classes()[0][cell] >= 0  # the radar samples only where there is data
    spent = cells.slew_cost * int(cells.move_dist[code >> 1]) + bat["sample_cost"] * took
    soc = min(bat["capacity"], soc - spent + bat["recharge"])  # onboard: read the battery
    codes.append(code)
print(json.dumps(codes))
