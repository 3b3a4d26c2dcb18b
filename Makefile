# Two entry points do all set-up on a fresh machine:
#   make demo   builds .venv/ and runs the built-in default scenario into out/demo
#   make test   builds .venv/ and runs the test suite
#   make docs   builds the documentation site into docs/_build/html (offline)
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test test-fast test-long venv bench docs browser clean
venv: $(STAMP)

$(STAMP): pyproject.toml scripts/find-python.sh
	@PYTHON=$$(scripts/find-python.sh) && echo "mefx: using $$PYTHON" && \
	  { [ -x $(PY) ] || $$PYTHON -m venv $(VENV); }
	@# uv resolves the same versions as pip and installs them in ~6 s against pip's ~70 s
	@# (measured on a warm cache, README § The suite's time); pip where uv cannot
	$(PY) -m pip install --quiet uv && $(VENV)/bin/uv pip install --quiet --python $(PY) -e '.[test]' \
	  || { $(PY) -m pip install --quiet --upgrade pip && $(PY) -m pip install --quiet -e '.[test]'; }
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/mefx demo --out out/demo

# one pytest worker per core, at most 4 (a test module stays on one worker: its fixtures
# are built once), the heavy modules first and the light ones last, longest first
# (tests/conftest.py HEAVY_FIRST, LIGHT_LAST; xdist would order them by their number of
# tests); JOBS=0 runs it in this one process
JOBS ?= $(shell n=$$(nproc 2>/dev/null || echo 2); [ $$n -gt 4 ] && n=4; echo $$n)
# every test, the long lane (-m long) included: what CI runs (.ci/run)
test: $(STAMP) browser
	$(VENV)/bin/python -m pytest -q -n $(JOBS) --dist loadfile --no-loadscope-reorder

# while developing: everything but the long lane
test-fast: $(STAMP) browser
	$(VENV)/bin/python -m pytest -q -n $(JOBS) --dist loadfile --no-loadscope-reorder -m "not long"

# the long lane alone: the benchmarks' pins and the independent transcription
test-long: $(STAMP)
	$(VENV)/bin/python -m pytest -q -n $(JOBS) --dist loadfile -m long

# the browser tests need a chromium; installed from Debian's packages where we may
browser:
	@scripts/ensure-chromium.sh

docs: $(STAMP)
	$(PY) -m sphinx -b html -W --keep-going -q docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

bench: $(STAMP)
	$(PY) benchmarks/ep.py

clean:
	rm -rf $(VENV) out docs/_build docs/_generated docs/demos
