#!/usr/bin/env bash
# Runs every cargo-fuzz target for a bounded time (FUZZ_SECONDS each,
# default 60) with a memory budget, starting from fuzz/seeds/<target>.
# Needs a nightly toolchain (rustup) and cargo-fuzz (installed when missing).
#
#   bash fuzz/run.sh                 # every target, 60 s each
#   FUZZ_SECONDS=300 bash fuzz/run.sh json_bodies
#
# A crash, a leak, an input over the memory budget (-rss_limit_mb,
# -malloc_limit_mb) or one that runs past -timeout stops that target with
# its reproducer in fuzz/artifacts/<target>/; the script then exits non-zero.
set -euo pipefail
cd "$(dirname "$0")"

SECONDS_EACH="${FUZZ_SECONDS:-60}"
RSS_MB="${FUZZ_RSS_MB:-2048}"
MALLOC_MB="${FUZZ_MALLOC_MB:-512}"
TIMEOUT_S="${FUZZ_TIMEOUT:-10}"

rustup toolchain list | grep -q '^nightly' || {
    echo "no nightly toolchain: 'rustup toolchain install nightly'" >&2
    exit 2
}
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked

targets=("$@")
[ ${#targets[@]} -gt 0 ] || mapfile -t targets < <(cargo +nightly fuzz list)

failed=()
for t in "${targets[@]}"; do
    echo "== fuzz $t (${SECONDS_EACH}s, rss ${RSS_MB} MB, malloc ${MALLOC_MB} MB)"
    corpus="corpus/$t"
    mkdir -p "$corpus"
    seeds=()
    [ -d "seeds/$t" ] && seeds=("seeds/$t")
    # The wall-clock bound covers the build as well as the run.
    if ! timeout --signal=INT --kill-after=30 "$((SECONDS_EACH + 900))" \
        cargo +nightly fuzz run "$t" "$corpus" "${seeds[@]}" -- \
        -max_total_time="$SECONDS_EACH" \
        -rss_limit_mb="$RSS_MB" -malloc_limit_mb="$MALLOC_MB" \
        -timeout="$TIMEOUT_S" -max_len=65536 -print_final_stats=1; then
        failed+=("$t")
    fi
done
if [ ${#failed[@]} -gt 0 ]; then
    echo "fuzz targets that failed: ${failed[*]} (reproducers in fuzz/artifacts/)"
    exit 1
fi
echo "every fuzz target ran ${SECONDS_EACH}s without a finding"
