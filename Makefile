# The two commands of the README: `make demo` and `make test`.
# Each creates .venv/ (with this package installed editable) when missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint paper bench clean chromium wheel docs

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[all,test,dev,docs]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/posegen demo --out out

# Headless Chromium for the viewer's browser test (Debian package); the
# test skips with its reason when it cannot be installed.
chromium:
	@command -v chromium >/dev/null 2>&1 || \
	  { (apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
	     apt-get install -y -qq chromium >/dev/null) \
	    || echo "chromium not installed: the browser test will skip"; }

# The suite, after ruff and mypy (CI runs exactly this).
test: $(STAMP) chromium lint
	$(BIN)/python -m pytest -q -n 2 --dist loadfile tests

lint: $(STAMP)
	$(BIN)/ruff check robust_region posegen robots tests benchmarks examples
	$(BIN)/ruff format --check robust_region posegen robots tests benchmarks examples
	$(BIN)/mypy

# The paper's experiments (about 15 minutes); `bench` adds the
# engineering benchmarks (about 20 minutes more).
paper: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py --all

# A wheel in dist/ (setuptools' build/ folder is removed after).
wheel: $(STAMP)
	$(BIN)/python -m pip wheel --quiet --no-deps --wheel-dir dist .
	rm -rf build

# The documentation site (Sphinx, warnings are errors) in docs/_build/html.
docs: $(STAMP)
	$(BIN)/python -m sphinx -W --keep-going -q -b html docs docs/_build/html

clean:
	rm -rf $(VENV) out build dist
