# rcdpr_ros: the two commands of the README.
#   make demo   run the simulated suite in closed loop (bootstraps .venv first)
#   make test   run every test (bootstraps .venv first); .ci/run calls this
PYTHON ?= python3
VENV   ?= .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# Second venv with Ubuntu 24.04's numpy/scipy (see requirements-ubuntu2404.txt).
CVENV  ?= .venv-ubuntu2404
CPY    := $(CVENV)/bin/python
CSTAMP := $(CVENV)/.installed
# pytest arguments, e.g. make test PYTEST_ARGS="-k allocation"
PYTEST_ARGS ?=

.PHONY: all venv test test-main test-ubuntu2404 demo bench clean
.PHONY: mutation

all: test

# The venv is rebuilt when the pins or the package metadata change, reused otherwise.
$(STAMP): requirements.txt constraints.txt setup.py setup.cfg package.xml
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --disable-pip-version-check -q -r requirements.txt -c constraints.txt
	$(VPY) -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e .
	@# setup.cfg puts console scripts in lib/rcdpr_ros (where `ros2 run` looks under colcon);
	@# link them into the venv's bin/ too.
	@for s in $(VENV)/lib/rcdpr_ros/*; do ln -sf ../lib/rcdpr_ros/$$(basename $$s) $(VENV)/bin/; done
	@touch $(STAMP)

venv: $(STAMP)

$(CSTAMP): requirements-ubuntu2404.txt
	@test -x $(CPY) || $(PYTHON) -m venv $(CVENV)
	$(CPY) -m pip install --disable-pip-version-check -q -r requirements-ubuntu2404.txt
	@touch $(CSTAMP)

# pytest-xdist workers for the offline tests (CPU bound); the DDS tests always run one at a time.
JOBS ?= 2
# pytest exits 5 when a selection (PYTEST_ARGS) holds no test of a phase: that phase passed.
NONE_OK := rc=$$?; [ $$rc -eq 5 ] && rc=0; exit $$rc
UBUNTU_LOG := $(CVENV)/last-run.log

# Every test on the pinned venv, and all but the DDS end-to-end tests on Ubuntu 24.04's numpy/scipy:
#   1. the offline tests of the pinned venv, on JOBS cores;
#   2. the DDS tests (one at a time: they are timing sensitive) and, meanwhile, at nice 19 so that it
#      only takes the CPU the DDS tests leave idle, the offline tests on Ubuntu 24.04's numpy/scipy
#      (their log is printed after the DDS tests). The lint test runs once (it reads the sources, not numpy).
# make test-main / make test-ubuntu2404 run one venv's share alone.
test: $(STAMP) $(CSTAMP)
	@echo '== offline tests (pinned venv, $(JOBS) workers)'
	@$(VPY) -m pytest -m "not ros" -n $(JOBS) $(PYTEST_ARGS); $(NONE_OK)
	@echo '== DDS end-to-end tests (pinned venv); the Ubuntu 24.04 numpy/scipy run goes on at nice 19'
	@PYTHONPATH=$(CURDIR) nice -n 19 $(CPY) -m pytest -q -m "not ros" -n $(JOBS) -p no:cacheprovider \
	    --ignore=tests/test_lint.py $(PYTEST_ARGS) > $(UBUNTU_LOG) 2>&1 & ubuntu=$$!; \
	$(VPY) -m pytest -m ros $(PYTEST_ARGS); rc=$$?; [ $$rc -eq 5 ] && rc=0; \
	wait $$ubuntu; urc=$$?; [ $$urc -eq 5 ] && urc=0; \
	echo '== offline tests on Ubuntu 24.04 numpy/scipy ($(UBUNTU_LOG))'; cat $(UBUNTU_LOG); \
	[ $$rc -eq 0 ] && [ $$urc -eq 0 ]

test-main: $(STAMP)
	@$(VPY) -m pytest -m "not ros" -n $(JOBS) $(PYTEST_ARGS); $(NONE_OK)
	@$(VPY) -m pytest -m ros $(PYTEST_ARGS); $(NONE_OK)

test-ubuntu2404: $(CSTAMP) $(STAMP)
	@PYTHONPATH=$(CURDIR) $(CPY) -m pytest -q -m "not ros" -n $(JOBS) -p no:cacheprovider --ignore=tests/test_lint.py \
	    $(PYTEST_ARGS); $(NONE_OK)

# make demo ROBOT=spatial_8prpr: another robot (default lab_4prpr)
ROBOT ?=
demo: $(STAMP)
	$(VENV)/bin/rcdpr demo $(if $(ROBOT),--robot $(ROBOT))

# Speed goals: each script prints p50/p99/max (or rates) and the ratio to a baseline of the same run.
bench: $(STAMP)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(VPY) $$b || exit 1; done

# Mutation testing of rcdpr_ros/core/ (not part of make test or CI; see docs/testing.md).
#   make mutation                       seeded sample of MUTATION_SAMPLE (100) mutants per module
#   make mutation MUTATION_MODE=full    every mutant (for a release; hours)
#   make mutation MUTATION_MODULES=wrench,aws
MSTAMP := $(VENV)/.mutation-installed
MUTATION_MODE ?= sample
MUTATION_MODULES ?=
MUTATION_ARGS ?=
$(MSTAMP): requirements-mutation.txt $(STAMP)
	$(VPY) -m pip install --disable-pip-version-check -q -r requirements-mutation.txt -c constraints.txt
	@touch $(MSTAMP)

mutation: $(MSTAMP)
	MUTATION_MODE=$(MUTATION_MODE) MUTATION_MODULES=$(MUTATION_MODULES) nice -n 10 $(VPY) mutation/run.py $(MUTATION_ARGS)

clean:
	rm -rf $(VENV) $(CVENV) build *.egg-info .pytest_cache
