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
# The facade's tests always build every adapter (a dev-dependency on itself with `full`); these
# check the feature sets a user builds: the default, and none of the built-in adapters.
step "cargo clippy: iie with default features, and without"
cargo clippy -p iie -- -D warnings
cargo clippy -p iie --no-default-features -- -D warnings
step "cargo test"
cargo test --workspace
step "slurm test (one-node cluster on localhost; IIE_SLURM_TEST=skip skips it)"
./scripts/slurm-test.sh
step "python package: pip install ./python + pytest"
cargo fmt --manifest-path python/Cargo.toml -- --check
# The pinned maturin from setup.sh builds it (no isolated build env to download); deps are
# setup.sh's too.
python -m pip install -q --disable-pip-version-check --no-build-isolation --no-deps --force-reinstall ./python
python -m pytest -q python/tests
if [ -f book/book.toml ]; then
  step "mdbook build + test"
  mdbook build book
  step "rustdoc for the book's API page"
  RUSTDOCFLAGS="-D warnings" cargo doc --no-deps -p iie-framework -p iie-models -p iie
  rm -rf book/book/api && cp -r target/doc book/book/api
  ./scripts/check-book-links.sh
fi
step "the tutorial env as an outside crate (clean target dir)"
./scripts/check-outside-crate.sh
step "all checks passed"
