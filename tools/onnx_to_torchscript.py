#!/usr/bin/env python3
"""ONNX -> TorchScript (.pt, fp16-stored) with onnx2torch + torch.jit.trace at a fixed input size,
checked against onnxruntime on real photos.

Usage: onnx_to_torchscript.py nanodet|movenet MODEL.onnx OUT.pt --size S --photos a.jpg b.jpg ...

Known onnx2torch 1.5.15 gaps handled here (tools/README.md):
  * GreaterOrEqual (opset 16) has no converter: rewritten as Not(Less(a, b)).
  * Size (opset 13) has no converter: tf2onnx folds it away when the input shape is fixed, which is why
    every model is converted per input size.
  * auto_pad=SAME_UPPER is not implemented: tf2onnx emits explicit pads for fixed shapes; we refuse
    a graph that still has it.
  * Resize linear + asymmetric converts silently wrong: we refuse a graph with it (ours use
    half_pixel) and, whatever the graph, compare the traced module's raw outputs with onnxruntime.
The traced module's parameters/buffers are stored as fp16 (the TFJS source weights are fp16) and are
upcast to f32 after loading; the comparison is made on the reloaded, upcast module.
"""
import argparse
import copy
import json
import sys

import numpy as np
import onnx
import onnxruntime as ort
import torch
from onnx import helper
from PIL import Image

# NanoDet's input normalisation (nanodet-m.yml), BGR order, 0..255 scale
MEAN_BGR = np.array([103.53, 116.28, 123.675], np.float32)
STD_BGR = np.array([57.375, 57.12, 58.395], np.float32)


def nanodet_input(rgb_u8):
    bgr = rgb_u8[..., ::-1].astype(np.float32)
    return np.ascontiguousarray(((bgr - MEAN_BGR) / STD_BGR).transpose(2, 0, 1)[None].astype(np.float32))

from onnx2torch import convert


def patch_onnx(model):
    g = model.graph
    new_nodes = []
    for n in g.node:
        if n.op_type == "GreaterOrEqual":
            tmp = n.output[0] + "__less"
            new_nodes.append(helper.make_node("Less", list(n.input), [tmp], name=n.name + "__less"))
            new_nodes.append(helper.make_node("Not", [tmp], list(n.output), name=n.name + "__not"))
            continue
        if n.op_type == "Size":
            raise SystemExit("Size op left in the graph: fix the input shape in tfjs_to_onnx.py")
        for a in n.attribute:
            if a.name == "auto_pad" and helper.get_attribute_value(a) not in (b"NOTSET", b"VALID"):
                raise SystemExit(f"{n.name}: auto_pad {helper.get_attribute_value(a)} not supported by onnx2torch")
            if n.op_type == "Resize" and a.name == "coordinate_transformation_mode":
                if helper.get_attribute_value(a) == b"asymmetric":
                    raise SystemExit(f"{n.name}: Resize asymmetric converts wrongly in onnx2torch")
        new_nodes.append(n)
    del g.node[:]
    g.node.extend(new_nodes)
    return model


class NanoDetWrap(torch.nn.Module):
    """[1,3,S,S] float BGR mean/std-normalised -> (scores [1,N,80] sigmoid, box distributions [1,N,44]), strides 8,16,32."""

    def __init__(self, inner):
        super().__init__()
        self.inner = inner

    def forward(self, x):
        o = self.inner(x)  # onnx output order: scores s8, s16, s32, boxes s8, s16, s32
        return torch.cat([o[0], o[1], o[2]], 1), torch.cat([o[3], o[4], o[5]], 1)


class MoveNetWrap(torch.nn.Module):
    """[1,S,S,3] int32 RGB 0..255 -> [1,6,56]."""

    def __init__(self, inner):
        super().__init__()
        self.inner = inner

    def forward(self, x):
        return self.inner(x)


def prep(kind, path, size):
    im = Image.open(path).convert("RGB").resize((size, size), Image.BILINEAR)
    a = np.asarray(im)
    if kind == "nanodet":
        return nanodet_input(a)
    return np.ascontiguousarray(a.astype(np.int32)[None])


def ort_outputs(sess, kind, x):
    outs = sess.run(None, {sess.get_inputs()[0].name: x})
    if kind == "nanodet":
        names = [o.name for o in sess.get_outputs()]
        order = np.argsort(names)
        outs = [outs[i] for i in order]
        return [np.concatenate(outs[:3], 1), np.concatenate(outs[3:], 1)]
    return [outs[0]]


def torch_outputs(mod, x):
    with torch.no_grad():
        o = mod(torch.from_numpy(x))
    if isinstance(o, torch.Tensor):
        o = (o,)
    return [t.numpy() for t in o]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("kind", choices=["nanodet", "movenet"])
    ap.add_argument("onnx")
    ap.add_argument("out")
    ap.add_argument("--size", type=int, required=True)
    ap.add_argument("--photos", nargs="+", required=True)
    ap.add_argument("--report", help="append a JSON line with the max abs diffs here")
    args = ap.parse_args()
    torch.set_num_threads(2)

    model = onnx.load(args.onnx)
    sess = ort.InferenceSession(args.onnx, providers=["CPUExecutionProvider"])
    patched = patch_onnx(model)
    inner = convert(patched).eval()
    wrap = (NanoDetWrap if args.kind == "nanodet" else MoveNetWrap)(inner).eval()
    example = torch.from_numpy(prep(args.kind, args.photos[0], args.size))
    with torch.no_grad():
        traced = torch.jit.trace(copy.deepcopy(wrap), example, check_trace=False)
    traced = traced.half()
    traced.save(args.out)
    reloaded = torch.jit.load(args.out).float().eval()

    diffs = {}
    for p in args.photos:
        x = prep(args.kind, p, args.size)
        ref = ort_outputs(sess, args.kind, x)
        f32 = torch_outputs(wrap, x)
        got = torch_outputs(reloaded, x)
        d_f32 = max(float(np.abs(a - b).max()) for a, b in zip(ref, f32))
        d_pt = max(float(np.abs(a - b).max()) for a, b in zip(ref, got))
        rng = max(float(np.abs(a).max()) for a in ref)
        diffs[p.split("/")[-1]] = {"onnx2torch_f32": d_f32, "pt_fp16_stored": d_pt, "max_abs_output": rng}
        print(f"{args.kind}@{args.size} {p}: max|ort - torch f32| = {d_f32:.3g}, "
              f"max|ort - .pt (fp16-stored, f32 run)| = {d_pt:.3g} (outputs up to {rng:.3g})", file=sys.stderr)
    if args.report:
        with open(args.report, "a") as f:
            f.write(json.dumps({"model": f"{args.kind}@{args.size}", "file": args.out.split("/")[-1], "diffs": diffs}) + "\n")


if __name__ == "__main__":
    main()
