# The two commands of the README. Each runs the idempotent setup first.
.PHONY: setup run test lint book

setup:
	@./scripts/setup.sh

# A short IIE run on the built-in combat simulator, with a progress bar; results under runs/.
run: setup
	@./scripts/run.sh

# Everything CI checks: formatting, clippy, all tests (unit, conformance, end-to-end), the book.
test: setup
	@./scripts/test.sh

lint: setup
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings

book: setup
	.venv/bin/mdbook build book
