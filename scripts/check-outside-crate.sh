#!/usr/bin/env bash
# CI's outside-crate test (issue 18): the book tutorial's rendezvous env built and tested as a
# user's own crate would be, in a temp dir with path dependencies, from a clean target dir,
# with only what scripts/new-env-crate.sh writes. Prints the cold build time.
#
# Usage: scripts/check-outside-crate.sh [--with-adapters] [--keep]
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
flag=""; keep=0
for a in "$@"; do
  case "$a" in
    --with-adapters) flag=--with-adapters ;;
    --keep) keep=1 ;;
    *) echo "usage: $0 [--with-adapters] [--keep]" >&2; exit 2 ;;
  esac
done
tmp=$(mktemp -d)
[ "$keep" = 1 ] || trap 'rm -rf "$tmp"' EXIT
crate="$tmp/iie-book-tutorial"
"$repo/scripts/new-env-crate.sh" "$crate" $flag
rm "$crate/src/lib.rs"
cp -r "$repo/book/tutorial/src" "$repo/book/tutorial/examples" "$repo/book/tutorial/recipes" \
  "$repo/book/tutorial/tests" "$crate/"
cd "$crate"
# Nothing from this repository's target dir or its .cargo/config.toml: the temp dir is outside.
export CARGO_TARGET_DIR="$crate/target"
unset RUSTFLAGS RUSTC_WRAPPER LIBTORCH
start=$(date +%s)
cargo build --tests --examples 2>&1 | tail -3
built=$(( $(date +%s) - start ))
cargo test 2>&1 | grep -E "^test result|FAILED|panicked" || true
cargo test --quiet >/dev/null 2>&1 || { cargo test 2>&1 | tail -30; exit 1; }
# The one-line binary answers as `iie` does, for the user's kind.
cargo run --quiet --example rendezvous -- check recipes/rendezvous_qmix.toml
echo "outside crate ${flag:-(no built-in adapters)}: cold build of tests + examples ${built} s"
