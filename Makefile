# srs-track: the two commands of the README's quick start, and a few more.
#   make demo   install what is missing, build, run the main job on the bundled samples
#   make test   install what is missing, build, run the whole test suite, fmt, clippy
#   make samples  regenerate samples/ with srs-track synth (deterministic: fixed seeds)

.PHONY: demo test deps bench samples

CARGO ?= cargo

deps:
	./scripts/install-deps.sh

demo: deps
	$(CARGO) build --release --locked
	./target/release/srs-track samples/helical-rolling/video.mp4 --calib samples/helical-rolling/floor.toml --robot samples/helical-rolling/robot.toml --gait helical-rolling --freq 0.5 --overlay --out reports/helical-rolling
	./target/release/srs-track samples/sidewinding/video.mp4 --calib samples/sidewinding/floor.toml --robot samples/sidewinding/robot.toml --gait sidewinding --freq 1 --overlay --out reports/sidewinding

test: deps
	$(CARGO) build --all-targets --locked
	$(CARGO) test --locked
	$(CARGO) fmt --all --check
	$(CARGO) clippy --all-targets --locked -- -D warnings

bench: deps
	$(CARGO) bench --locked

# The bundled sample trials: 6 s at 1280 x 720, 30 fps, default noise and slip.
SAMPLE_ARGS = --duration 6 --width 1280 --height 720 --quiet
samples: deps
	$(CARGO) build --release --locked
	./target/release/srs-track synth --gait sidewinding --seed 1 $(SAMPLE_ARGS) --out samples/sidewinding
	./target/release/srs-track synth --gait helical-rolling --seed 2 $(SAMPLE_ARGS) --out samples/helical-rolling
	ffmpeg -v error -y -i samples/sidewinding/video.mp4 -vf "select=eq(n\,90)" -frames:v 1 -q:v 3 docs/sample-sidewinding.jpg
	ffmpeg -v error -y -i samples/helical-rolling/video.mp4 -vf "select=eq(n\,90)" -frames:v 1 -q:v 3 docs/sample-helical-rolling.jpg
