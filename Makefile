# Two entry points do all set-up on a fresh machine:
#   make demo   builds .venv/ and runs the built-in default scenario into out/demo
#   make test   builds .venv/ and runs the test suite
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test venv bench clean
venv: $(STAMP)

$(STAMP): pyproject.toml scripts/find-python.sh
	@PYTHON=$$(scripts/find-python.sh) && echo "mefx: using $$PYTHON" && \
	  { [ -x $(PY) ] || $$PYTHON -m venv $(VENV); }
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/mefx demo --out out/demo

test: $(STAMP)
	$(VENV)/bin/python -m pytest -q

bench: $(STAMP)
	$(PY) benchmarks/ep.py

clean:
	rm -rf $(VENV) out
