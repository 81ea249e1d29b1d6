# The two front-door commands: `make run` (the console on the simulated rig)
# and `make test` (the whole test suite). Both install what is missing first.
.PHONY: setup run test bench bench-build lint

setup:
	./scripts/setup.sh

run: setup
	cargo run --release --locked --

# Every test in its own process under cargo-nextest (.config/nextest.toml:
# no retries, a timeout for a hang, the wall-clock rigs one at a time).
test: setup
	cargo nextest run --locked --workspace --no-fail-fast
	./crates/rigproto/check-no-std.sh

# The benches built (not run) with the tests' profile, so they reuse its
# artifacts; `make bench` runs them.
bench-build:
	cargo build --locked --benches --profile test

bench:
	cargo bench --locked

lint:
	cargo fmt --check
	cargo clippy --locked --all-targets -- -D warnings
