#!/usr/bin/env bash
# What `make test` and CI run, after scripts/setup.sh.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
export PATH="$PWD/.venv/bin:$PATH"
step() { echo "== $*" >&2; }
step "cargo fmt --check"
cargo fmt --all -- --check
step "cargo clippy"
cargo clippy --workspace --all-targets -- -D warnings
step "cargo test"
cargo test --workspace
step "slurm test (one-node cluster on localhost; IIE_SLURM_TEST=skip skips it)"
./scripts/slurm-test.sh
if [ -f book/book.toml ]; then
  step "mdbook build + test"
  mdbook build book
  ./scripts/check-book-links.sh
fi
step "all checks passed"
