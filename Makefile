# srs-track: the two commands of the README's quick start, and a few more.
#   make demo   install what is missing, build, run srs-track on the bundled sample
#   make test   install what is missing, build, run the whole test suite, fmt, clippy

.PHONY: demo test deps bench

CARGO ?= cargo

deps:
	./scripts/install-deps.sh

demo: deps
	$(CARGO) build --release --locked
	./target/release/srs-track model --gait sidewinding --out reports/model-sidewinding
	./target/release/srs-track model --gait helical-rolling --out reports/model-helical-rolling

test: deps
	$(CARGO) build --all-targets --locked
	$(CARGO) test --locked
	$(CARGO) fmt --all --check
	$(CARGO) clippy --all-targets --locked -- -D warnings

bench: deps
	$(CARGO) bench --locked
