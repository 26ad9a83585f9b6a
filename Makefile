# Two commands on a fresh machine: `make demo` and `make test`. Both bootstrap .venv first.
SHELL := /bin/bash
VENV := .venv
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)
PYTEST_ARGS ?=

.PHONY: bootstrap demo test bench clean

bootstrap:
	@tools/bootstrap

demo: bootstrap
	vpr-smoke

test: bootstrap
	python -m pytest $(PYTEST_ARGS)

clean:
	rm -rf $(VENV) build install log
