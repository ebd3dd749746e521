#!/usr/bin/env bash
# Runs the golden tests (the suite's, the regression runner's example
# folder and the embedding example's pinned frames) as a machine that rounds
# differently would: lavapipe limited to SSE4.1 (128-bit vectors, 4-lane
# subgroups) instead of the CPU's AVX2. Mesa's shader cache is bypassed so that no AVX2 code is reused.
#   scripts/portability.sh [CAPS]   CAPS: sse4.1 (default), sse2, ...
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/ensure-deps.sh
caps="${1:-sse4.1}"
export GALLIUM_OVERRIDE_CPU_CAPS="$caps" MESA_SHADER_CACHE_DISABLE=true
exec cargo test --no-fail-fast \
    -p penumbra-tests --test scene_goldens --test shadows --test shadow_filters \
    --test ambient_occlusion --test golden_harness \
    -p penumbra --test regress -p penumbra-embed-example --test pin
