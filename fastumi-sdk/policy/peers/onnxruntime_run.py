"""Runs an ONNX model with onnxruntime (CPU) on inputs from a JSON file and prints the
outputs as JSON: `python onnxruntime_run.py MODEL INPUTS.json`.

INPUTS.json: {"name": {"shape": [...], "dtype": "float32" | "uint8", "data": [...]}, ...}
Output: {"name": {"shape": [...], "data": [...]}, ...} for every model output.
"""

import json
import sys

import numpy as np
import onnxruntime as ort


def main():
    model, inputs_path = sys.argv[1], sys.argv[2]
    with open(inputs_path) as f:
        spec = json.load(f)
    feeds = {
        name: np.asarray(v["data"], dtype=v["dtype"]).reshape(v["shape"]) for name, v in spec.items()
    }
    session = ort.InferenceSession(model, providers=["CPUExecutionProvider"])
    names = [o.name for o in session.get_outputs()]
    outputs = session.run(names, feeds)
    print(json.dumps({n: {"shape": list(o.shape), "data": o.astype(np.float64).ravel().tolist()} for n, o in zip(names, outputs)}))


if __name__ == "__main__":
    main()
