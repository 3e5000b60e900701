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

## Main job: the smoke suite (PyBullet headless, shipped checkpoints) -> runs/smoke/report.md
run: $(STAMP)
	$(VENV)/bin/arch run scenarios/smoke.yaml --workers 2 --out runs/smoke

## Test suite (unit tests + simulation tests marked `sim`).
test: $(STAMP)
	$(VENV)/bin/python -m pytest -q

clean:
	rm -rf $(VENV) out .pytest_cache
