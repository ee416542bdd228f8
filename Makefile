# Two commands set everything up on a fresh machine with only Python 3.11:
#   make demo   -> creates/refreshes .venv, runs the main job (the paper's experiments) into out/reproduction
#   make test   -> creates/refreshes .venv, runs the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= out

.PHONY: demo validate test test-explore mutate bench lint clean

$(BIN)/.installed: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev,ray,video,export]"
	touch $@

demo: $(BIN)/.installed
	$(BIN)/quadsim reproduce --out $(OUT)/reproduction

validate: $(BIN)/.installed
	$(BIN)/quadsim validate --out $(OUT)/validation

test: $(BIN)/.installed
	$(BIN)/python -m pytest

# The property-based tests with fresh randomness and 10x the examples (tests/hypothesis_profiles.py), to look for
# new counterexamples on purpose; --hypothesis-show-statistics prints the worst case each `target` found.
test-explore: $(BIN)/.installed
	QUADSIM_HYPOTHESIS_PROFILE=explore $(BIN)/python -m pytest -m hypothesis --hypothesis-show-statistics

# Mutation testing of the modules whose numbers are published (tests/mutate.py; hours of CPU, not in CI's run):
# every surviving mutant is listed, and out/mutate/survivors.json holds them.
mutate: $(BIN)/.installed
	$(BIN)/python -m pip install --quiet -e ".[mutate]"
	PATH="$(abspath $(BIN)):$$PATH" $(BIN)/python tests/mutate.py --out $(OUT)/mutate

bench: $(BIN)/.installed
	$(BIN)/quadsim bench physics
	$(BIN)/quadsim bench observer
	$(BIN)/quadsim bench closed_loop
	$(BIN)/quadsim bench batch
	$(BIN)/quadsim bench vector_env
	$(BIN)/quadsim bench recording
	$(BIN)/quadsim bench live_rerun
	$(BIN)/quadsim bench campaign

lint: $(BIN)/.installed
	$(BIN)/ruff check quadsim assets envs agents tests examples
	$(BIN)/ruff format --check quadsim assets envs agents tests examples

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info
