# `make demo` runs the whole pipeline on the simulated scene; `make test` runs every test.
# Both create and fill .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test check arm64-wheels arm64-check chaos soak bench eval eval-live venv clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	# peers whose metadata pip cannot satisfy here (service/tools/eval_tracking.py, bench/openradar_peer.py)
	$(BIN)/pip install --quiet --no-deps norfair==2.3.0 filterpy==2.0.0 trackeval==1.3.0 openradar==1.0.1
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/fusewatch demo

# every test but those that measure rates and timing of real processes two at a time (one per
# core; a file's tests on one worker, so a module's fixture is made once), then those (marked
# exclusive) one at a time, as their rates need the machine; the slowest of each said, for CI's time
test: $(STAMP) check
	$(BIN)/python -m pytest -q -m "not exclusive" -n 2 --dist loadfile --durations=15 tests
	$(BIN)/python -m pytest -q -m exclusive --durations=15 tests

# types (mypy --strict, pydantic plugin) and lint (ruff), on every `make test`
check: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

# every dependency as arm64 wheels for JetPack 6's, Pi OS bookworm's and trixie's Pythons (needs
# PyPI; CI runs it before the tests: .ci/run)
arm64-wheels: $(STAMP)
	UV=$(BIN)/uv .ci/arm64-wheels

# long checks, not in CI (the tests run short versions of chaos and soak): ten minutes of faults;
# an hour with YOLOX-Nano; the install on an arm64 Debian root under qemu (as root). Each writes its JSON to docs/report/.
chaos: $(STAMP)
	$(BIN)/python -m bench.chaos --out docs/report/chaos.json
	$(BIN)/python -m bench.report write

soak: $(STAMP)
	$(BIN)/python -m bench.soak --out docs/report/soak.json
	$(BIN)/python -m bench.report write

arm64-check: $(STAMP)
	bench/arm64-check.sh
	$(BIN)/python -m bench.report write

# every benchmark / every evaluation on one clock / the rigs through real processes (on the wall
# clock: apart, so that make eval takes minutes); each writes its JSON to docs/report/ and docs/REPORT.md
bench: $(STAMP)
	$(BIN)/python -m bench.report bench

eval: $(STAMP)
	$(BIN)/python -m bench.report eval

eval-live: $(STAMP)
	$(BIN)/python -m bench.report eval-live

clean:
	rm -rf $(VENV) .pytest_cache
