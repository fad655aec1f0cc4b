#!/usr/bin/env bash
# Writes the bfloat16 copies of the frozen detector models (assets/models/*-bf16.pt) with
# tools/bf16_torchscript.cpp; run after tools/freeze_models.sh. See tools/README.md.
#
#   export LIBTORCH="$(tools/install-libtorch.sh | tail -n1)"
#   bash tools/bf16_models.sh
set -euo pipefail

source "$(dirname "$0")/torchscript_tool.sh"
build_tool bf16_torchscript

convert() { # IN OUT KIND D0 D1 D2 D3: through a temporary file, then rename
    local tmp="$WORK/$2"
    rm -f "$tmp"
    "$WORK/bf16_torchscript" "$MODELS/$1" "$tmp" "${@:3}"
    mv "$tmp" "$MODELS/$2"
}
# NanoDet as the detector runs it: a three-view strip (detect::nanodet::strip_width).
convert nanodet-416.pt nanodet-416-bf16.pt float 1 3 416 1248
convert movenet-multipose-256.pt movenet-multipose-256-bf16.pt int32 1 256 256 3
sha256sum "$MODELS/nanodet-416-bf16.pt" "$MODELS/movenet-multipose-256-bf16.pt"
