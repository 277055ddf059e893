#!/usr/bin/env bash
# make fuzz: builds the libFuzzer targets with clang (AddressSanitizer + UBSan) in build-fuzz/,
# runs each for FUZZ_SECONDS (default 60), FUZZ_JOBS at a time, from the seed corpus plus what
# earlier runs found (build-fuzz/corpus/), and prints executions and crashes per target. Each
# target runs in libFuzzer's fork mode, which goes on after a finding, so that every finding of
# the run is written.
# Crash inputs land in build-fuzz/crashes/<target>/; copy them to tests/fuzz/regressions/<target>/
# once fixed, so that unit_fuzz_tests replays them.
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=${FUZZ_SECONDS:-60}
JOBS=${FUZZ_JOBS:-$(nproc 2>/dev/null || echo 2)}
TARGETS=${FUZZ_TARGETS:-"scene_json params_json vtu csv image"}
B=build-fuzz
command -v clang++ >/dev/null || { echo "fuzz: clang++ is missing (scripts/install-deps.sh --fuzz installs clang and libclang-rt-dev)" >&2; exit 2; }
if [ ! -f $B/CMakeCache.txt ]; then
  CC=clang CXX=clang++ cmake -S . -B $B -DCMAKE_BUILD_TYPE=RelWithDebInfo -DLUNGMPS_FUZZ=ON -DLUNGMPS_BUILD_TESTS=OFF \
    -DLUNGMPS_ITK_LIB="${LUNGMPS_ITK_LIB:-$PWD/build/segmentation/liblungmps_itk.a}" >/dev/null
fi
cmake --build $B -j"$JOBS" --target lungmps-fuzz-seeds $(for t in $TARGETS; do printf 'fuzz_%s ' "$t"; done)
rm -rf $B/seeds && $B/bin/lungmps-fuzz-seeds $B/seeds
mkdir -p $B/logs
run_one() {
  local t=$1
  mkdir -p $B/corpus/$t $B/crashes/$t
  # -rss_limit_mb: an input that makes a reader allocate more than this is reported (oom-*).
  # Each target gets its own scratch folder (the entries write the input to a temporary file).
  mkdir -p $B/tmp/$t
  # Full malloc stacks for the targets that run VTK and ITK readers, so that the suppressions
  # of their known leaks (tests/fuzz/lsan.supp) match by function name.
  local unwind=1
  case $t in vtu|image) unwind=0 ;; esac
  TMPDIR=$PWD/$B/tmp/$t ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1:fast_unwind_on_malloc=$unwind \
    LSAN_OPTIONS=suppressions=$PWD/tests/fuzz/lsan.supp:print_suppressions=0 UBSAN_OPTIONS=print_stacktrace=1 \
    $B/bin/fuzz_$t -max_total_time="$SECS" -rss_limit_mb=2048 -timeout=30 -print_final_stats=1 \
      -fork=1 -ignore_crashes=1 -ignore_ooms=1 -ignore_timeouts=1 \
      -artifact_prefix=$B/crashes/$t/ $B/corpus/$t $B/seeds/$t > $B/logs/$t.log 2>&1 || true
}
export -f run_one; export B SECS
printf '%s\n' $TARGETS | xargs -P "$JOBS" -I{} bash -c 'run_one {}'
printf '%-12s %8s %12s %10s %8s %8s\n' target seconds executions exec/s corpus crashes
bad=0
for t in $TARGETS; do
  # fork mode: the parent's last "#N: cov: ... exec/s: R ..." line has the totals.
  last=$(grep -E '^#[0-9]+: cov' $B/logs/$t.log | tail -1 || true)
  execs=$(echo "$last" | sed -E 's/^#([0-9]+):.*/\1/')
  rate=$(echo "$last" | grep -oE 'exec/s:? [0-9]+' | awk '{print $2}' || true)
  corpus=$(ls $B/corpus/$t | wc -l)
  crashes=$(ls $B/crashes/$t 2>/dev/null | wc -l || true)
  printf '%-12s %8s %12s %10s %8s %8s\n' "$t" "$SECS" "${execs:-?}" "${rate:-?}" "$corpus" "$crashes"
  [ "$crashes" -eq 0 ] || bad=1
done
if [ $bad -ne 0 ]; then
  echo "fuzz: crashes found; inputs under $B/crashes/, logs under $B/logs/" >&2
  exit 1
fi
