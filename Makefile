# Two entry points; each creates .venv and installs the project on first use.
PY ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: run test install clean

$(STAMP): pyproject.toml
	bash scripts/install_system_deps.sh
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -e '.[test,ray]'
	touch $(STAMP)

install: $(STAMP)

## Main job: build the Stool workcell headless and render it (initial and goal poses).
run: $(STAMP)
	$(VENV)/bin/arch task render tasks/stool.yaml --out out/stool.png

## Test suite (unit tests + simulation tests marked `sim`).
test: $(STAMP)
	$(VENV)/bin/python -m pytest -q

clean:
	rm -rf $(VENV) out .pytest_cache
