#!/usr/bin/env python3
"""Convert a TFJS graph model (model.json + .bin) to ONNX (opset 17) with tensorflow + tf2onnx.

Usage: tfjs_to_onnx.py MODEL.json OUT.onnx [--input-shape NAME=1,H,W,C ...]

Steps (see tools/README.md):
  1. rebuild a TensorFlow GraphDef from the JSON topology and put the weights (fp16-quantised in the
     .bin, stored as float32 consts; int32 as is) into the Const nodes;
  2. TFJS has no int64: every DT_INT64 attribute becomes DT_INT32 (the weights are int32 already);
  3. split TFJS/grappler fused ops (_FusedConv2D, FusedDepthwiseConv2dNative: conv + BiasAdd +
     activation) into plain TF ops, which tf2onnx handles;
  4. fill attributes that newer TensorFlow requires but old TFJS graphs lack, from TensorFlow's own op
     definitions (defaults);
  5. tf2onnx 1.17 still calls np.product, removed in numpy 2: alias it to np.prod.
"""
import argparse
import json
import os
import sys

import numpy as np

if not hasattr(np, "product"):
    np.product = np.prod  # tf2onnx 1.17 uses np.product (removed in numpy 2.0)

import tensorflow as tf  # noqa: E402
from google.protobuf import json_format  # noqa: E402
from tensorflow.core.framework import graph_pb2, types_pb2  # noqa: E402
from tensorflow.python.framework import op_def_registry  # noqa: E402

DTYPES = {"float32": np.float32, "int32": np.int32, "bool": np.bool_, "float16": np.float16, "uint8": np.uint8}


def load_weights(model_json, base_dir):
    weights = {}
    for group in model_json["weightsManifest"]:
        data = b"".join(open(os.path.join(base_dir, p), "rb").read() for p in group["paths"])
        off = 0
        for w in group["weights"]:
            shape = [int(s) for s in w["shape"]]
            count = int(np.prod(shape)) if shape else 1
            q = w.get("quantization")
            if q is not None:
                qdt = q["dtype"]
                itemsize = np.dtype(DTYPES[qdt]).itemsize
                raw = np.frombuffer(data, dtype=DTYPES[qdt], count=count, offset=off)
                off += count * itemsize
                if qdt == "float16":
                    arr = raw.astype(np.float32)
                else:  # affine uint8/uint16 quantisation
                    arr = raw.astype(np.float32) * q["scale"] + q["min"]
                arr = arr.astype(DTYPES[w["dtype"]])
            else:
                dt = DTYPES[w["dtype"]]
                arr = np.frombuffer(data, dtype=dt, count=count, offset=off).copy()
                off += count * np.dtype(dt).itemsize
            weights[w["name"]] = arr.reshape(shape)
        if off != len(data):
            raise SystemExit(f"weights: read {off} of {len(data)} bytes")
    return weights


def int64_to_int32(attr_map):
    for v in attr_map.values():
        if v.HasField("type") and v.type == types_pb2.DT_INT64:
            v.type = types_pb2.DT_INT32
        if v.HasField("list") and len(v.list.type):
            v.list.type[:] = [types_pb2.DT_INT32 if t == types_pb2.DT_INT64 else t for t in v.list.type]


def unfuse(graph_def):
    """Split _FusedConv2D / FusedDepthwiseConv2dNative into conv + BiasAdd (+ activation)."""
    out = graph_pb2.GraphDef()
    out.versions.CopyFrom(graph_def.versions)
    out.library.CopyFrom(graph_def.library)
    for n in graph_def.node:
        if n.op not in ("_FusedConv2D", "FusedDepthwiseConv2dNative"):
            out.node.add().CopyFrom(n)
            continue
        fused = [s.decode() for s in n.attr["fused_ops"].list.s]
        base_op = "Conv2D" if n.op == "_FusedConv2D" else "DepthwiseConv2dNative"
        conv = out.node.add()
        conv.name = n.name + "/_conv"
        conv.op = base_op
        conv.input.extend(n.input[:2])
        for k in ("T", "strides", "padding", "data_format", "dilations", "explicit_paddings"):
            if k in n.attr:
                conv.attr[k].CopyFrom(n.attr[k])
        if base_op == "Conv2D" and "use_cudnn_on_gpu" in n.attr:
            conv.attr["use_cudnn_on_gpu"].CopyFrom(n.attr["use_cudnn_on_gpu"])
        prev = conv.name
        extra = list(n.input[2:])
        ops = list(fused)
        if not ops or ops[0] != "BiasAdd":
            raise SystemExit(f"{n.name}: unsupported fused ops {fused}")
        b = out.node.add()
        b.name = n.name + "/_bias" if len(ops) > 1 else n.name
        b.op = "BiasAdd"
        b.input.extend([prev, extra[0]])
        b.attr["T"].CopyFrom(n.attr["T"])
        if "data_format" in n.attr:
            b.attr["data_format"].CopyFrom(n.attr["data_format"])
        prev = b.name
        for i, op in enumerate(ops[1:]):
            a = out.node.add()
            a.name = n.name if i == len(ops) - 2 else f"{n.name}/_act{i}"
            a.op = op
            a.attr["T"].CopyFrom(n.attr["T"])
            if op == "LeakyRelu":
                a.attr["alpha"].f = n.attr["leakyrelu_alpha"].f if "leakyrelu_alpha" in n.attr else 0.2
                a.input.append(prev)
            else:
                if op not in ("Relu", "Relu6", "Elu", "Sigmoid", "Tanh"):
                    raise SystemExit(f"{n.name}: unsupported fused activation {op}")
                a.input.append(prev)
            prev = a.name
    return out


def fill_defaults(graph_def):
    filled = {}
    for n in graph_def.node:
        op_def = op_def_registry.get(n.op)
        if op_def is None:
            continue
        for a in op_def.attr:
            if a.name not in n.attr and a.HasField("default_value"):
                n.attr[a.name].CopyFrom(a.default_value)
                filled.setdefault(n.op, set()).add(a.name)
    return filled


def build_graph_def(path):
    model = json.load(open(path))
    weights = load_weights(model, os.path.dirname(os.path.abspath(path)))
    topo = dict(model["modelTopology"])
    if not topo.get("versions"):
        topo.pop("versions", None)
    gd = json_format.ParseDict(topo, graph_pb2.GraphDef(), ignore_unknown_fields=True)
    for n in gd.node:
        int64_to_int32(n.attr)
        if n.op == "Const" and n.name in weights:
            arr = weights[n.name]
            n.attr["value"].tensor.CopyFrom(tf.make_tensor_proto(arr, dtype=tf.as_dtype(arr.dtype), shape=arr.shape))
            n.attr["dtype"].type = tf.as_dtype(arr.dtype).as_datatype_enum
    missing = [n.name for n in gd.node if n.op == "Const" and "value" not in n.attr]
    if missing:
        raise SystemExit(f"consts without weights: {missing[:5]}")
    gd = unfuse(gd)
    filled = fill_defaults(gd)
    print(f"filled default attrs: { {k: sorted(v) for k, v in filled.items()} }", file=sys.stderr)
    return model, gd


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model_json")
    ap.add_argument("out_onnx")
    ap.add_argument("--input-shape", action="append", default=[], help="NAME=d0,d1,... fixes a placeholder shape")
    args = ap.parse_args()
    model, gd = build_graph_def(args.model_json)
    shapes = dict(s.split("=") for s in args.input_shape)
    for n in gd.node:
        if n.op == "Placeholder" and n.name in shapes:
            dims = [int(d) for d in shapes[n.name].split(",")]
            n.attr["shape"].shape.Clear()
            for d in dims:
                n.attr["shape"].shape.dim.add().size = d
    sig = model["signature"]
    inputs = [v["name"] for v in sig["inputs"].values()]
    outputs = [v["name"] for v in sig["outputs"].values()]
    # keep the outputs in a stable order (by name)
    outputs = sorted(outputs)
    import tf2onnx  # noqa: E402

    model_proto, _ = tf2onnx.convert.from_graph_def(
        gd, input_names=inputs, output_names=outputs, opset=17, output_path=args.out_onnx
    )
    print(f"wrote {args.out_onnx}: inputs {inputs} outputs {outputs}", file=sys.stderr)


if __name__ == "__main__":
    main()
