# Two commands on a fresh machine: `make demo` and `make test`. Both bootstrap .venv first.
SHELL := /bin/bash
VENV := .venv
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)
PYTEST_ARGS ?=

.PHONY: bootstrap demo test bench clean

bootstrap:
	@tools/bootstrap

# The live graph (player, 10 technique nodes, voter) on the bundled Corridor bag, then the report.
demo: bootstrap
	rm -f reports/live_decisions.jsonl && mkdir -p reports
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-42} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
	  vpr-launch src/vpr_voter/launch/corridor.yaml --record reports/live_decisions.jsonl
	vpr-evaluate bags/corridor_ballots --top-k 1,5,10,20 --out reports/corridor --calibrate --quiet
	@echo "live decisions: reports/live_decisions.jsonl; report: reports/corridor/summary.md"

test: bootstrap
	python -m pytest $(PYTEST_ARGS)

clean:
	rm -rf $(VENV) build install log
