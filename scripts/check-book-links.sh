#!/usr/bin/env bash
# Fails on relative links in the built book that point at files that do not exist. The rustdoc
# copied under api/ is rustdoc's own (links into undocumented deps are its business).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../book/book"
status=0
while IFS= read -r -d '' page; do
  dir=$(dirname "$page")
  for href in $(grep -o 'href="[^"#:]*' "$page" | sed 's/href="//' | sort -u); do
    [ -z "$href" ] && continue
    if [ ! -e "$dir/$href" ]; then
      echo "broken link in ${page#./}: $href" >&2
      status=1
    fi
  done
done < <(find . -path ./api -prune -o -name '*.html' -print0)
exit $status
