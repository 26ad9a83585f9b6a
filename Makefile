# Two commands on a fresh machine: `make demo` and `make test`. Both bootstrap .venv first.
SHELL := /bin/bash
VENV := .venv
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)
export PATH := $(CURDIR)/$(VENV)/bin:$(PATH)
PYTEST_ARGS ?=
# The CNN techniques' torch (requirements-cnn.lock): unset, installed when pip can reach its CPU build;
# CNN=1 installs it or fails saying why; CNN=0 leaves it out.
CNN ?=

.PHONY: bootstrap demo test test-extended test-all bench clean

bootstrap:
	@CNN='$(CNN)' tools/bootstrap

# The live graph (player, 10 technique nodes, voter) on the bundled Corridor bag, then the report;
# then the posed example (bags/campus: a map and a later run imported with vpr-import route): poses on
# /vpr/pose live, and the localisation metrics in its report.
demo: bootstrap
	rm -f reports/live_decisions.jsonl reports/campus_decisions.jsonl && mkdir -p reports
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-42} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
	  vpr-launch src/vpr_voter/launch/corridor.yaml --record reports/live_decisions.jsonl
	vpr-evaluate bags/corridor_ballots --top-k 1,5,10,20 --out reports/corridor --calibrate --quiet
	@echo "live decisions: reports/live_decisions.jsonl; report: reports/corridor/summary.md"
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-42} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
	  vpr-launch src/vpr_voter/launch/campus.yaml --record reports/campus_decisions.jsonl
	vpr-evaluate bags/campus/queries --map bags/campus/map --techniques hog,sad --top-k 1,5 --out reports/campus --quiet
	@echo "posed example: reports/campus_decisions.jsonl; localisation: reports/campus/summary.md"

test: bootstrap
	@# Compile the rule kernels once, in one process, before the tests' processes need them (numba's cache).
	python -c "from vpr_voter.voting.rules import RULES; from vpr_voter.voting.vote import warm_up; warm_up(RULES)"
	python -m pytest -n 2 --dist loadgroup -m "not extended" $(PYTEST_ARGS)
	@# The rule kernels once more as the plain Python they are written in, on fewer random profiles.
	NUMBA_DISABLE_JIT=1 VPR_RULE_TEST_SCALE=0.2 VPR_PROFILES=150 python -m pytest -q -p no:cacheprovider \
	  tests/test_rules.py tests/test_rules_pref_voting.py tests/test_rule_registry.py

# The extended tests: a colcon build of the workspace, whole live graphs on the bundled bags, the evaluator
# interrupted while it votes over 3,000 frames. `make test-all` (and CI) runs both sets.
test-extended: bootstrap
	python -m pytest -n 2 --dist loadgroup -m extended $(PYTEST_ARGS)

test-all: test test-extended

clean:
	rm -rf $(VENV) build install log
