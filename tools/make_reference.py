#!/usr/bin/env python3
"""Save onnxruntime reference raw outputs for the committed photo, for tests/detect_reference.rs.

Usage: make_reference.py ONNX_DIR NANODET_PHOTO MOVENET_PHOTO OUT_DIR

Writes to OUT_DIR:
  nanodet-416-input.png     the 416x416 RGB image (PIL bilinear resize of NANODET_PHOTO), fed BGR
                            mean/std normalised as in src/detect/nanodet.rs
  nanodet-416-output.bin    f32 little-endian [3549, 46]: per anchor (strides 8,16,32 row-major) the
                            person (0) and car (2) sigmoid scores, then the 44 GFL box logits
  movenet-256-input.png     the 256x256 RGB network input (MOVENET_PHOTO squashed)
  movenet-256-output.bin    f32 little-endian [6, 56]: the raw MoveNet MultiPose output
  reference.json            shapes, source photo and tool versions
The Rust test feeds the same PNGs through the committed .pt files and compares.
"""
import json
import os
import sys

import numpy as np
import onnxruntime as ort
from PIL import Image

# NanoDet's input normalisation (nanodet-m.yml), BGR order, 0..255 scale
MEAN_BGR = np.array([103.53, 116.28, 123.675], np.float32)
STD_BGR = np.array([57.375, 57.12, 58.395], np.float32)


def nanodet_input(rgb_u8):
    bgr = rgb_u8[..., ::-1].astype(np.float32)
    return np.ascontiguousarray(((bgr - MEAN_BGR) / STD_BGR).transpose(2, 0, 1)[None].astype(np.float32))


def main():
    onnx_dir, photo, mphoto, out = sys.argv[1:5]
    os.makedirs(out, exist_ok=True)
    src = Image.open(photo).convert("RGB")

    im = src.resize((416, 416), Image.BILINEAR)
    im.save(os.path.join(out, "nanodet-416-input.png"))
    a = np.asarray(Image.open(os.path.join(out, "nanodet-416-input.png")).convert("RGB"))
    x = nanodet_input(a)
    sess = ort.InferenceSession(os.path.join(onnx_dir, "nanodet.onnx"), providers=["CPUExecutionProvider"])
    names = [o.name for o in sess.get_outputs()]
    outs = dict(zip(names, sess.run(None, {sess.get_inputs()[0].name: x})))
    srt = [outs[n] for n in sorted(names)]
    scores = np.concatenate(srt[:3], 1)[0]
    boxes = np.concatenate(srt[3:], 1)[0]
    ref = np.concatenate([scores[:, [0, 2]], boxes], 1).astype("<f4")
    ref.tofile(os.path.join(out, "nanodet-416-output.bin"))

    im = Image.open(mphoto).convert("RGB").resize((256, 256), Image.BILINEAR)
    im.save(os.path.join(out, "movenet-256-input.png"))
    a = np.asarray(Image.open(os.path.join(out, "movenet-256-input.png")).convert("RGB"))
    x = np.ascontiguousarray(a.astype(np.int32)[None])
    sess = ort.InferenceSession(os.path.join(onnx_dir, "movenet256.onnx"), providers=["CPUExecutionProvider"])
    mv = sess.run(None, {sess.get_inputs()[0].name: x})[0][0].astype("<f4")
    mv.tofile(os.path.join(out, "movenet-256-output.bin"))

    meta = {
        "nanodet": {"photo": os.path.basename(photo), "input": "nanodet-416-input.png", "output": "nanodet-416-output.bin", "shape": list(ref.shape),
                    "columns": "score person, score car, 44 box logits (4 sides x 11 bins)"},
        "movenet": {"photo": os.path.basename(mphoto), "input": "movenet-256-input.png", "output": "movenet-256-output.bin", "shape": list(mv.shape)},
        "onnxruntime": ort.__version__,
    }
    json.dump(meta, open(os.path.join(out, "reference.json"), "w"), indent=2)
    print(json.dumps(meta, indent=2))


if __name__ == "__main__":
    main()
