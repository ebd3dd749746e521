#!/usr/bin/env bash
# Penumbra's entry point: installs missing system packages, then
#   ./penumbra.sh render [SCENE] [OPTIONS]   renders a scene to a PNG (release build)
#   ./penumbra.sh test                        runs the whole test suite
#   ./penumbra.sh <other penumbra command>    e.g. info, bench
set -euo pipefail
cd "$(dirname "$0")"

if ! command -v cargo >/dev/null; then
    echo "penumbra: cargo not found; install Rust from https://rustup.rs" >&2
    exit 1
fi
./scripts/ensure-deps.sh

case "${1:-}" in
    test)
        shift
        # Validation (with synchronization validation) is forced on inside the tests.
        # --no-fail-fast: one failing test binary must not hide the others' results.
        exec cargo test --workspace --no-fail-fast "$@"
        ;;
    "")
        exec cargo run --release --quiet -p penumbra -- --help
        ;;
    *)
        exec cargo run --release --quiet -p penumbra -- "$@"
        ;;
esac
