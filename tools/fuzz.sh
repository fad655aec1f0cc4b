#!/usr/bin/env bash
# Runs each fuzz target (fuzz/fuzz_targets/) for a fixed time, one after the other, with
# libFuzzer through cargo-fuzz:
#   tools/fuzz.sh [SECONDS] [TARGET…]     (default 600 s each; all targets)
# Needs `cargo install cargo-fuzz`. cargo-fuzz passes nightly-only flags (-Zsanitizer, -Cpasses),
# so on a stable toolchain RUSTC_BOOTSTRAP=1 is set. No sanitizer: see the README ("Fuzzing").
# `-fork=1` (one child process at a time) with `-ignore_crashes/timeouts/ooms` keeps fuzzing
# after a crash for the whole time, so one run finds more than the first bug.
# New inputs go to fuzz/work/TARGET (not committed), seeds are read from fuzz/corpus/TARGET,
# crashes land in fuzz/artifacts/TARGET/, and each run's log in fuzz/work/TARGET.log (the last
# lines hold libFuzzer's final stats: `stat::number_of_executed_units`, …).
# FUZZ_TARGET_DIR overrides the build folder (default fuzz/target).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-600}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(gltf glb obj objects manifest)
fi
export RUSTC_BOOTSTRAP=1
# The fuzz binaries link libtorch (through the svm_insert library) but, unlike svm-insert's own
# binaries (build.rs), carry no rpath to it.
LIBTORCH_LIB="$(readlink -f .libtorch)/lib"
export LD_LIBRARY_PATH="$LIBTORCH_LIB${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
target_dir="${FUZZ_TARGET_DIR:-fuzz/target}"
# Limits per input: 10 s (a slow input is reported as a timeout) and 2 GiB of memory (the
# loaders cap what they allocate far below; libFuzzer's default is also 2048 MB).
timeout_s=10
rss_mb=2048
for t in "${targets[@]}"; do
    mkdir -p "fuzz/work/$t" "fuzz/artifacts/$t"
    echo "== $t: ${seconds} s" >&2
    nice -n 19 cargo fuzz run --sanitizer none --target-dir "$target_dir" "$t" \
        "fuzz/work/$t" "fuzz/corpus/$t" -- \
        -max_total_time="$seconds" -timeout="$timeout_s" -rss_limit_mb="$rss_mb" \
        -print_final_stats=1 -fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1 \
        2>&1 | tee "fuzz/work/$t.log" | grep -E \
        '^(#[0-9]+: |INFO: fuzzed|==[0-9]+== ERROR|SUMMARY|stat::|Done )' | tail -n 4 || true
    if [ -n "$(ls -A "fuzz/artifacts/$t")" ]; then
        echo "!! $t: crash inputs in fuzz/artifacts/$t/" >&2
    fi
done
