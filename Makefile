# srs-track: the two commands of the README's quick start, and a few more.
#   make demo   install what is missing, build, run the main job on the bundled samples
#   make test   install what is missing, build, run the whole test suite, fmt, clippy
#   make samples  regenerate samples/ with srs-track synth (deterministic: fixed seeds)
#   make sweep    make the sweep sample's clips (samples/sweep/, not committed) and batch them

.PHONY: demo test deps bench samples sweep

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

# The sweep sample: 2 gaits x 3 frequencies, 4.5 s each, then the batch over its manifest.
SWEEP_ARGS = --duration 4.5 --width 1280 --height 720 --quiet
sweep: deps
	$(CARGO) build --release --locked
	for f in 0.75 1.0 1.25; do ./target/release/srs-track synth --gait sidewinding --freq $$f --seed 21 $(SWEEP_ARGS) --out samples/sweep/sidewinding-$$f || exit 1; done
	for f in 0.25 0.5 0.75; do ./target/release/srs-track synth --gait helical-rolling --freq $$f --seed 22 $(SWEEP_ARGS) --out samples/sweep/helical-rolling-$$f || exit 1; done
	./target/release/srs-track batch samples/sweep/trials.csv --out reports/sweep
