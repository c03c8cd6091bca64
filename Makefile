# evade's two commands. Both first run the idempotent system setup.
.PHONY: setup test demo bench

CARGO ?= cargo

setup:
	@bash scripts/setup.sh

# Build and run every test: format, lints, unit/property/integration tests, the layering rule,
# and the quick demo through the built binary.
test: setup
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --locked -- -D warnings
	$(CARGO) clippy --locked --bin evade --features frame-camera -- -D warnings
	$(CARGO) test --workspace --locked
	bash scripts/check-layering.sh
	$(CARGO) build --locked --profile test --bin evade
	./target/debug/evade demo --quick --out target/demo-quick

# Build release and run the main job.
demo: setup
	$(CARGO) build --release --locked
	./target/release/evade demo

bench: setup
	$(CARGO) bench --workspace
