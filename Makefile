# The two commands of the README, and a few helpers.  Each target does its own set-up.
.PHONY: run watch test test-latest test-bookworm lint bench clean

STATE_DIR ?= $(CURDIR)/state
SEED ?= 0

# The main job: the daemon on the simulated playground, learning online, in real time,
# telemetry on tcp://127.0.0.1:5555 (watch it with `make watch` in another terminal).
run:
	@scripts/bootstrap.sh latest
	.venv/bin/robotd run --hal "sim://pbig?seed=$(SEED)" --state-dir "$(STATE_DIR)" --mode learn

watch:
	@scripts/bootstrap.sh latest
	.venv/bin/robotd watch tcp://127.0.0.1:5555

# Lint, types, and the whole suite on the newest releases and on Debian bookworm's versions.
test: lint test-latest test-bookworm

lint:
	@scripts/bootstrap.sh latest
	.venv/bin/ruff check .
	.venv/bin/mypy

test-latest:
	@scripts/bootstrap.sh latest
	.venv/bin/python -m pytest -n 2 -q

test-bookworm:
	@scripts/bootstrap.sh bookworm
	.venv-bookworm/bin/python -m pytest -n 2 -q -p no:cacheprovider

bench:
	@scripts/bootstrap.sh latest
	.venv/bin/robotd bench

clean:
	rm -rf .venv .venv-bookworm .pytest_cache .mypy_cache .ruff_cache
