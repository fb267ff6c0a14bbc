# srs-track: the two commands of the README's quick start, and a few more.
#   make demo   install what is missing, build, run the gait model and calibrate the bundled sample
#   make test   install what is missing, build, run the whole test suite, fmt, clippy
#   make samples  regenerate samples/ with srs-track synth (deterministic: fixed seeds)

.PHONY: demo test deps bench samples

CARGO ?= cargo

deps:
	./scripts/install-deps.sh

demo: deps
	$(CARGO) build --release --locked
	./target/release/srs-track model --gait sidewinding --out reports/model-sidewinding
	./target/release/srs-track model --gait helical-rolling --out reports/model-helical-rolling
	./target/release/srs-track calibrate samples/sidewinding/video.mp4 --calib samples/sidewinding/floor.toml --out reports/calibrate-sidewinding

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
