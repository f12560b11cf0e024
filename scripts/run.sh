#!/usr/bin/env bash
# What `make run` runs, after scripts/setup.sh.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cargo run --release -p iie-framework --example quickstart
