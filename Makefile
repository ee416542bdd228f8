# Two commands set everything up on a fresh machine with only Python 3.11:
#   make demo   -> creates/refreshes .venv, runs the main job (the paper's experiments) into out/reproduction
#   make test   -> creates/refreshes .venv, runs the test suite
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= out

.PHONY: demo validate test test-explore mutate bench lint clean docs docs-serve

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
	$(BIN)/quadsim bench closed_loop --airframe crazyflie2x
	$(BIN)/quadsim bench closed_loop --airframe firefly
	$(BIN)/quadsim bench batch
	$(BIN)/quadsim bench vector_env
	$(BIN)/quadsim bench vector_env --airframe crazyflie2x --sizes 1 256
	$(BIN)/quadsim bench recording
	$(BIN)/quadsim bench live_rerun
	$(BIN)/quadsim bench campaign
	$(BIN)/quadsim bench compile

# The documentation site (mkdocs.yml, docs/) into $(OUT)/site, strictly: a broken link or reference, a page missing
# from the navigation or a docstring Griffe cannot parse fails the build. Its pictures come from commands:
# docs/gen/gen_figures.py draws the figures (mkdocs' hook, when missing) and the browser test saves the web viewer's
# screenshot (run here when it is missing: it needs apt-get install chromium tesseract-ocr).
DOCS_ASSETS ?= $(OUT)/docs-assets
$(BIN)/.docs-installed: $(BIN)/.installed pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[docs]"
	touch $@

docs: $(BIN)/.docs-installed
	test -f $(DOCS_ASSETS)/rerun-web-viewer.png || QUADSIM_SCREENSHOT_DIR=$(abspath $(DOCS_ASSETS)) MUJOCO_GL=egl \
		$(BIN)/python -m pytest -q -p no:cacheprovider tests/test_web_viewer.py -k view_web
	NO_MKDOCS_2_WARNING=1 QUADSIM_DOCS_ASSETS=$(abspath $(DOCS_ASSETS)) MUJOCO_GL=egl $(BIN)/mkdocs build --strict

docs-serve: docs
	NO_MKDOCS_2_WARNING=1 QUADSIM_DOCS_ASSETS=$(abspath $(DOCS_ASSETS)) MUJOCO_GL=egl $(BIN)/mkdocs serve --strict --dev-addr 127.0.0.1:8000

lint: $(BIN)/.installed
	$(BIN)/ruff check quadsim assets envs agents tests examples
	$(BIN)/ruff format --check quadsim assets envs agents tests examples

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info
