# Entry points of the repository. Every target bootstraps what it needs from a fresh clone.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast bench experiments lint clean apt-test-deps

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

.venv: $(STAMP)

# Debian packages some tests need: socat (the RTU pseudo-terminal pair), chromium (the HMI page
# in a headless browser). Installed only when missing.
apt-test-deps:
	@missing=""; command -v socat >/dev/null 2>&1 || missing="$$missing socat"; \
	test -x /usr/bin/chromium || missing="$$missing chromium"; \
	if [ -n "$$missing" ]; then \
	  echo "apt-get install$$missing"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	fi

demo: .venv
	$(BIN)/python -m demo

test: .venv apt-test-deps
	$(BIN)/python -m pytest -q

# The inner loop: the suite without the slow, process and browser tests (markers in
# pyproject.toml); `make test` stays the whole suite.
test-fast: .venv
	$(BIN)/python -m pytest -q -m "not slow and not process and not browser"

bench: .venv
	$(BIN)/python -m bench

# The paper's experiments on virtual time (about an hour on 2 cores; resumes where it stopped).
experiments: .venv
	$(BIN)/python -m experiments

lint: .venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports .importlinter --no-cache

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
