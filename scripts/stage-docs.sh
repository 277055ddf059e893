#!/usr/bin/env bash
# Writes each stage's --help into its guide, docs/stages/<stage>.md, between the lines
# "<!-- help:begin -->" and "<!-- help:end -->" (appended with a heading where the guide has none),
# so that the guides show every option as the binaries have it (the unit test Docs.StageGuides
# checks that they do). Usage: scripts/stage-docs.sh [BIN_DIR] (default build/bin).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/bin}
for f in docs/stages/*.md; do
  stage=$(basename "$f" .md)
  exe="$bin/lungmps-$stage"
  [ -x "$exe" ] || { echo "stage-docs: $exe is not built" >&2; exit 1; }
  help=$("$exe" --help)
  python3 - "$f" "$stage" "$help" <<'PY'
import sys
path, stage, help_text = sys.argv[1], sys.argv[2], sys.argv[3]
text = open(path).read()
block = "<!-- help:begin -->\n```text\n" + help_text.rstrip("\n") + "\n```\n<!-- help:end -->"
b, e = text.find("<!-- help:begin -->"), text.find("<!-- help:end -->")
if b >= 0 and e > b:
    text = text[:b] + block + text[e + len("<!-- help:end -->"):]
else:
    text = text.rstrip("\n") + "\n\n## Every option (`lungmps-" + stage + " --help`)\n\n" + block + "\n"
open(path, "w").write(text)
PY
done
echo "stage-docs: $(ls docs/stages/*.md | wc -l) guides written" >&2
