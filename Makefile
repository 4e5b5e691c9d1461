# plpipe developer commands. `make demo` and `make test` create .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench install clean

$(STAMP): pyproject.toml setup.py pipeline/plpipe/core/_rls_kernel.c pipeline/plpipe/core/_kinematics_kernel.c pipeline/plpipe/core/_fusion_kernel.c pipeline/plpipe/core/_extremes_kernel.c
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,dask]'
	$(BIN)/python -m compileall -q pipeline/plpipe
	touch $(STAMP)

install: $(STAMP)
	@echo "plpipe is installed: $(BIN)/plpipe (or 'source $(BIN)/activate', then plpipe)"

demo: $(STAMP)
	$(BIN)/plpipe run raw/demo-weaving

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) processed/*/ reports/*/ .pytest_cache
