#!/usr/bin/env bash
# The C++ sources against .clang-format: lists the files clang-format would change and exits 1;
# with --fix, rewrites them. Exit 77 (a skip for CTest) when clang-format 14 is not installed.
set -euo pipefail
cd "$(dirname "$0")/.."
CF=$(command -v clang-format-14 || true)
if [ -z "$CF" ] && command -v clang-format > /dev/null && clang-format --version | grep -q 'version 14\.'; then CF=clang-format; fi
if [ -z "$CF" ]; then
  echo "check-format: clang-format 14 is not installed (scripts/install-deps.sh installs it)" >&2
  exit 77
fi
mapfile -t files < <(find bench particles pipeline segmentation solver tests -name '*.cpp' -o -name '*.hpp' | grep -v '^tests/fuzz/regressions/' | sort)
if [ "${1:-}" = "--fix" ]; then
  "$CF" -i --style=file "${files[@]}"
  echo "check-format: ${#files[@]} files formatted" >&2
  exit 0
fi
# One clang-format for all files; each file it would change is named in its diagnostics.
out=$("$CF" --style=file --dry-run --Werror "${files[@]}" 2>&1 || true)
mapfile -t bad < <(printf '%s\n' "$out" | sed -n 's/^\([^:]*\):[0-9]*:[0-9]*: error:.*/\1/p' | sort -u)
if [ ${#bad[@]} -gt 0 ] && [ -n "${bad[0]}" ]; then
  echo "check-format: ${#bad[@]} of ${#files[@]} files are not as .clang-format lays them out (make format fixes them):" >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "check-format: ${#files[@]} files as .clang-format lays them out" >&2
