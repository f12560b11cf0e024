# Sourced by the benchmark scripts (from the repository root): sets IIE to the binary to run.
# IIE=path runs a fixed binary (e.g. a copy under target/release, so that rebuilding while the
# runs go on changes nothing); the default builds and runs target/release/iie.
if [ -z "${IIE:-}" ]; then
  cargo build --release --bin iie
  IIE=$PWD/target/release/iie
fi
