# Sourced by tools/freeze_models.sh and tools/bf16_models.sh: the paths they share and the build
# of their C++ tools against libtorch.
#
#   LIBTORCH  libtorch 2.13.0, as for the build (tools/install-libtorch.sh)
#   WORK      scratch directory for the compiled tool (default: a new mktemp -d)

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
: "${LIBTORCH:?set LIBTORCH to libtorch 2.13.0 (export LIBTORCH=\"\$(tools/install-libtorch.sh | tail -n1)\")}"
WORK="${WORK:-$(mktemp -d)}"
MODELS="$ROOT/assets/models"

build_tool() { # NAME: compiles tools/NAME.cpp to $WORK/NAME
    g++ -O2 -std=c++20 -w "$ROOT/tools/$1.cpp" -o "$WORK/$1" \
        -I"$ROOT/tools" -I"$LIBTORCH/include" -I"$LIBTORCH/include/torch/csrc/api/include" \
        -L"$LIBTORCH/lib" -Wl,-rpath,"$LIBTORCH/lib" -ltorch_cpu -lc10
}
