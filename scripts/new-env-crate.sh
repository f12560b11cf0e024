#!/usr/bin/env bash
# Sets up a crate outside this repository for your own env (the book's "Your env in its own
# crate"): Cargo.toml with the versions the framework uses, and the .cargo/config.toml that
# finds this checkout's libtorch. Run ./scripts/setup.sh here first.
#
# Usage: scripts/new-env-crate.sh DIR [--with-adapters]
#   DIR             the crate to create (its folder name is the package name); an existing
#                   Cargo.toml or .cargo/config.toml there is never overwritten
#   --with-adapters link the built-in combat and particle adapters too (iie's default features)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
dir=${1:?usage: scripts/new-env-crate.sh DIR [--with-adapters]}
features='default-features = false'
[ "${2:-}" = "--with-adapters" ] && features='default-features = true'
[ -n "${2:-}" ] && [ "$2" != "--with-adapters" ] && { echo "unknown option $2" >&2; exit 2; }
if [ ! -e "$repo/.libtorch/lib/libtorch_cpu.so" ]; then
  echo "error: $repo/.libtorch is not set up; run $repo/scripts/setup.sh first" >&2
  exit 1
fi
for f in "$dir/Cargo.toml" "$dir/.cargo/config.toml"; do
  if [ -e "$f" ]; then echo "error: $f exists; not overwriting it" >&2; exit 1; fi
done
name=$(basename "$dir" | tr -c 'a-zA-Z0-9_\n-' '-')
mkdir -p "$dir/src" "$dir/.cargo"
libtorch=$(readlink -f "$repo/.libtorch")
cat >"$dir/Cargo.toml" <<TOML
[package]
name = "$name"
version = "0.1.0"
edition = "2021"
publish = false

[dependencies]
# The trait, the spec types, the encoder and the conformance suite; no libtorch.
iie-framework = { path = "$repo/framework" }
# The same major versions as the framework: rand 0.10 renamed the traits (\`random_range\` is
# not found on 0.9's Rng), and two rand versions cannot share one seeded stream.
serde = { version = "1.0", features = ["derive"] }
typetag = "0.2"
rand = "0.9"
rand_chacha = "0.9"
# The command line (train / resume / eval / plot / check / conformance / bench) for your env,
# through iie::cli::main_with. Without default features it links none of the built-in adapters.
iie = { path = "$repo", $features }

[dev-dependencies]
tempfile = "3"

# Training in debug builds is too slow without optimised dependencies.
[profile.dev]
opt-level = 1

[profile.dev.package."*"]
opt-level = 2
TOML
cat >"$dir/.cargo/config.toml" <<TOML
# Written by $repo/scripts/new-env-crate.sh: tch finds this checkout's libtorch
# (torch 2.13.0 from its .venv) at build time, and binaries find it at run time by rpath.
[env]
LIBTORCH = "$libtorch"
LIBTORCH_BYPASS_VERSION_CHECK = "1"

[build]
rustflags = ["-C", "link-arg=-Wl,-rpath,$libtorch/lib"]
TOML
# The dependency versions this checkout is tested with (cargo drops what the crate does not use);
# a fresh resolution can pick newer ones, e.g. an inventory whose macros warn on this toolchain.
[ -e "$dir/Cargo.lock" ] || cp "$repo/Cargo.lock" "$dir/Cargo.lock"
[ -e "$dir/src/lib.rs" ] || printf '//! %s: an env for the iie framework (see the book, "Implement the trait").\n' "$name" >"$dir/src/lib.rs"
echo "created $dir (package $name): Cargo.toml, Cargo.lock, .cargo/config.toml, src/lib.rs"
