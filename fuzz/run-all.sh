#!/usr/bin/env bash
# Runs every fuzz target in turn for SECONDS seconds each (default 120), one process at a time, seeding each corpus
# from the bad-input corpus and the fixtures; crashes go to fuzz/artifacts/TARGET/. Needs cargo-fuzz and a nightly
# toolchain. The targets run without a sanitizer (`-s none`): the workspace forbids unsafe code, so the bugs to find
# are panics (failed checks, overflow, out-of-bounds indexing, huge allocations), which libFuzzer catches as crashes.
#   fuzz/run-all.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")"
seconds="${1:-120}"
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
    targets=(map_yaml image cmu_map carmen_log cmu_log params tree text_tables)
fi
cargo +nightly fuzz build -s none
bin="${CARGO_TARGET_DIR:-target}/x86_64-unknown-linux-gnu/release"
bad=../fixtures/bad
seed() {
    local t="$1" dir="corpus/$1"
    mkdir -p "$dir"
    case "$t" in
        map_yaml) cp "$bad"/map-*.yaml "$bad"/good.yaml ../fixtures/maps/*.yaml "$dir"/ ;;
        image) cp "$bad"/*.pgm "$bad"/*.png "$dir"/ ;;
        cmu_map) cp "$bad"/cmu-*.dat* "$dir"/ ;;
        carmen_log) cp "$bad"/*.clf "$dir"/ && head -c 3000 ../fixtures/logs/csail-corrected-head300.log > "$dir"/csail ;;
        cmu_log) cp "$bad"/cmu-*.log "$dir"/ && head -c 4000 ../fixtures/logs/robotdata1-head300.log > "$dir"/robotdata1 ;;
        params) cp "$bad"/params-*.yaml "$bad"/good-dual.yaml ../fixtures/real/params/*.yaml "$dir"/ ;;
        tree) cp "$bad"/tree-*.tree "$dir"/ && tail -c +46 "$bad"/tree-stale.tree > "$dir"/payload ;;
        text_tables)
            local i=0
            for f in "$bad"/*.traj "$bad"/tum-*.txt "$bad"/join-*.txt "$bad"/relations-* ../fixtures/logs/ALIGNMENT_derived.txt; do
                for k in 0 1 2 3 4; do (printf "\\x0$k"; head -c 2000 "$f") > "$dir/s$i-$k"; done
                i=$((i + 1))
            done ;;
    esac
}
for t in "${targets[@]}"; do
    seed "$t"
    mkdir -p "artifacts/$t"
    echo "== $t: ${seconds} s"
    "$bin/$t" "corpus/$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=8192 \
        -artifact_prefix="artifacts/$t/" -print_final_stats=1 2>&1 | tail -n 20
done
