#!/usr/bin/env bash
# Fuzzes the scene loader with cargo-fuzz (libFuzzer, AddressSanitizer, debug
# assertions and overflow checks on).
#
#   scripts/fuzz.sh SECONDS [LIBFUZZER-FLAG...]  fuzz for SECONDS seconds
#   scripts/fuzz.sh --minimize FILE               shrink a crashing input FILE
#
# libFuzzer stops at the first crash; `scripts/fuzz.sh 900 -fork=1
# -ignore_crashes=1` keeps going and collects every crash it finds.
#
# Seeds are the shared test models (../shared/scenes beside the clone), the
# project's own scenes (assets/*.glb) and the kept regression inputs
# (crates/passes/tests/fuzz-regressions/). Crashes, leaks, timeouts and
# out-of-memory inputs land in fuzz/artifacts/scene_loader/: minimize them,
# fix the loader, and keep the minimized input in
# crates/passes/tests/fuzz-regressions/ (the test suite loads each one).
#
# Installs cargo-fuzz when missing. cargo-fuzz passes nightly-only flags
# (-Zsanitizer=address); a stable toolchain accepts them with
# RUSTC_BOOTSTRAP=1, so no nightly is needed.
set -euo pipefail
cd "$(dirname "$0")/.."

usage() {
    echo "usage: $0 SECONDS [LIBFUZZER-FLAG...] | $0 --minimize FILE" >&2
    exit 2
}
[ $# -ge 1 ] || usage

if ! command -v cargo-fuzz >/dev/null; then
    echo "fuzz.sh: installing cargo-fuzz" >&2
    cargo install cargo-fuzz --locked
fi
export RUSTC_BOOTSTRAP=1

shared=../shared/scenes
if [ ! -d "$shared/valid" ]; then
    echo "fuzz.sh: $shared not found: the shared test models must lie beside the clone" >&2
    exit 1
fi

# External buffers and images of the seeds, in one folder the target resolves
# URIs against (their names do not collide).
side_files="$PWD/fuzz/side-files"
mkdir -p "$side_files"
find "$shared" -type f ! -name '*.gltf' ! -name '*.glb' ! -name '*.md' ! -name 'COPYRIGHT*' \
    -exec cp -f {} "$side_files/" \;
export PENUMBRA_FUZZ_FILES="$side_files"

# Inputs up to 256 KiB (larger seeds are cut there); 2 GiB of memory: a
# malicious count that makes the loader allocate more is a bug to fix, as is
# any input taking over 10 s.
limits=(-max_len=262144 -rss_limit_mb=2048 -timeout=10)
# glTF's property names, so mutations build documents, not just noise.
dict=(-dict="$PWD/fuzz/gltf.dict")

if [ "$1" = "--minimize" ]; then
    [ $# -eq 2 ] || usage
    input="$(realpath "$2")"
    cd fuzz
    exec cargo fuzz tmin scene_loader "$input" -- "${limits[@]}"
fi
cd fuzz

seconds="$1"
shift
case "$seconds" in
    '' | *[!0-9]*) usage ;;
esac

corpus=corpus/scene_loader
mkdir -p "$corpus"
# Seeds are named after their path so that same-named files do not overwrite each other.
while IFS= read -r -d '' seed; do
    cp -f "$seed" "$corpus/seed-$(echo "$seed" | sed 's#^\(\.\./\)*##' | tr '/' '_')"
done < <(find "../$shared" ../assets ../crates/passes/tests/fuzz-regressions -type f \
    \( -name '*.gltf' -o -name '*.glb' -o -path '*fuzz-regressions/*' \) ! -name '*.md' -print0)

cargo fuzz run scene_loader "$corpus" -- -max_total_time="$seconds" "${limits[@]}" "${dict[@]}" "$@"
