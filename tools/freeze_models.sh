#!/usr/bin/env bash
# Freeze the models in place: assets/models/nanodet-416.pt and movenet-multipose-256.pt become
# frozen f32 TorchScript (tools/freeze_torchscript.cpp: one inlined graph, parameters as constants;
# outputs bit-identical to the unfrozen modules on seeded inputs), and the traced
# selfie-segmentation-256.pt (tools/convert_segmentation.sh) is frozen too. Explicit symmetric zero
# pads are folded into the convolutions. A model whose graph comes out the same is left as it is.
# Needs g++ and LIBTORCH (libtorch 2.13.0, as for the build; tools/install-libtorch.sh). Runs once
# after tools/convert.sh and tools/convert_segmentation.sh; its outputs are committed.
#
#   WORK  scratch directory for the compiled tool (default: a new mktemp -d; tools/torchscript_tool.sh)
set -euo pipefail

source "$(dirname "$0")/torchscript_tool.sh"
build_tool freeze_torchscript

freeze() { # NAME KIND D0 D1 D2 D3: freeze MODELS/NAME through a temporary file, then rename
    local tmp="$WORK/$1"
    rm -f "$tmp"
    "$WORK/freeze_torchscript" "$MODELS/$1" "$tmp" "${@:2}"
    if [ -f "$tmp" ]; then mv "$tmp" "$MODELS/$1"; fi
}
freeze nanodet-416.pt float 1 3 416 416
freeze movenet-multipose-256.pt int32 1 256 256 3
freeze selfie-segmentation-256.pt float 1 3 256 256
sha256sum "$MODELS/nanodet-416.pt" "$MODELS/movenet-multipose-256.pt" "$MODELS/selfie-segmentation-256.pt"
