#!/usr/bin/env bash
# Install libtorch 2.13.0 (the version tch 0.26.0 expects) from PyPI's torch wheel into a small venv
# at a persistent path, then print the LIBTORCH directory on the last line of stdout.
#
#   SVM_INSERT_LIBTORCH_VENV  venv location (default: $HOME/.cache/svm-insert/libtorch-venv)
#   PYTHON                    python interpreter to create the venv with (default: python3)
#
# Usage:  export LIBTORCH="$(tools/install-libtorch.sh | tail -n1)"
#
# Only the torch wheel and the two CUDA runtime wheels its shared libraries link against are installed
# (--no-deps): `import torch` fails in this venv (no cuDNN), which is fine — the Rust side only needs
# libtorch's shared libraries under $LIBTORCH/lib. Idempotent: a complete install is reused.
set -euo pipefail

TORCH_VERSION=2.13.0
VENV="${SVM_INSERT_LIBTORCH_VENV:-$HOME/.cache/svm-insert/libtorch-venv}"
PY="${PYTHON:-python3}"

find_libtorch() {
    local d
    for d in "$VENV"/lib/python3*/site-packages/torch; do
        if [ -f "$d/lib/libtorch_cpu.so" ] && [ -f "$d/version.py" ] \
            && grep -q "__version__ = '${TORCH_VERSION}" "$d/version.py"; then
            echo "$d"
            return 0
        fi
    done
    return 1
}

if ! LT="$(find_libtorch)"; then
    echo "installing libtorch ${TORCH_VERSION} into $VENV ..." >&2
    "$PY" -m venv "$VENV"
    "$VENV/bin/pip" install --quiet --disable-pip-version-check --no-deps \
        "torch==${TORCH_VERSION}" 'nvidia-cuda-runtime==13.0.96.*' 'nvidia-cuda-cupti==13.0.85.*' >&2
    LT="$(find_libtorch)" || { echo "error: libtorch not found in $VENV after install" >&2; exit 1; }
fi
echo "$LT"
