# ptss_aftc: one entry point for people and CI. Everything installs into .venv.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: all venv test test-fast test-realtime demo paper-batch paper-rates calibrate bench acceptance margins study \
        study-integrity studies graph-evidence soak real-loop colcon-check clean

all: test

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(PY) requirements.txt setup.py
	$(PY) -m pip install -q -r requirements.txt
	$(PY) -m pip install -q -e . --no-deps
	touch $(STAMP)

venv: $(STAMP)

## The tests: unit, batch acceptance, ROS integration, faults, bags, packaging (colcon).
test: $(STAMP)
	$(PY) -m pytest -q --durations=20 test

## The tests that start no ROS participant, judge no wall time and take < 5 s each (the
## lanes are the markers in test/conftest.py), spread over FAST_JOBS workers (pytest-xdist).
FAST_JOBS ?= auto
test-fast: $(STAMP)
	$(PY) -m pytest -q --durations=10 -n $(FAST_JOBS) -m "not ros and not realtime and not slow" test

## The tests that judge wall time or real-time behaviour.
test-realtime: $(STAMP)
	$(PY) -m pytest -q --durations=10 -m realtime test

## The main job: the paper's experiments through the ROS graph (lockstep) → results/report.md
demo: $(STAMP)
	$(PY) -m ptss_sim.ros.demo --out results --force

## The paper's tables from the ROS-free batch runner (results/paper-batch.md).
paper-batch: $(STAMP)
	@mkdir -p results
	$(PY) -m ptss_sim.batch --paper --output results/paper-batch.md

## The paper preset at 2, 5, 10 and 20 kHz on the four experiments (results/paper-rates.md).
paper-rates: $(STAMP)
	@mkdir -p results
	$(PY) -m ptss_sim.closed_loop.rates --output results/paper-rates.md

## Lab acceptance study on the simulator: identify G5, model orders vs extra torque, bandwidths (to 1 Hz at delays 0-3), step test.
acceptance: $(STAMP)
	$(PY) -m ptss_sim.closed_loop.acceptance --out results

## The loop-gain box per loop delay (sampled-data margins) and its (K1, K2) plot.
margins: $(STAMP)
	@mkdir -p results
	$(PY) -m ptss_aftc.lab.margins_cli --plot results/margins.png

## Robustness study on dask.distributed (LocalCluster, one worker per core) → results/study.md
study: $(STAMP)
	$(PY) -m ptss_sim.closed_loop.robustness_study config/studies/default.yaml --out results

## The control-integrity evidence: AFTC default, delays 0-6, 0.2 N·m noise, 120 s → results/integrity/study.md
study-integrity: $(STAMP)
	$(PY) -m ptss_sim.closed_loop.robustness_study config/studies/control_integrity.yaml --out results/integrity

## The AFTC in a real loop (ROS-free): delay-and-noise evidence, adaptive vs frozen, ablation, friction family → results/studies.md, docs/img/friction_learned.png
studies: $(STAMP)
	@mkdir -p results
	$(PY) -m ptss_sim.closed_loop.studies all --output results/studies.md

## The delay-and-noise cases as 60 s lockstep loading tests through the ROS graph → results/graph-evidence.md
graph-evidence: $(STAMP)
	@mkdir -p results
	$(PY) -m ptss_sim.ros.graph_evidence --output results/graph-evidence.md

## Benchmarks: step costs, batch and lockstep speed, real-time loop timing → results/bench.md
bench: $(STAMP)
	$(PY) -m bench.run

## Soak (not part of make test): 10 min, two real-time processes, loading tests repeating, a participant joining every SOAK_VISITORS s (0: none) → results/soak.md
SOAK_PROFILE ?= rt
SOAK_DRIVER ?= loading_test
SOAK_VISITORS ?= 10
SOAK_SCHEDULING ?= fifo
soak: $(STAMP)
	$(PY) -m bench.soak --minutes 10 --profile $(SOAK_PROFILE) --driver $(SOAK_DRIVER) \
		--visitors $(SOAK_VISITORS) --scheduling $(SOAK_SCHEDULING)

## The extra-torque test in the real loop, 5 runs against the lockstep figure → results/real_loop.md
real-loop: $(STAMP)
	$(PY) -m bench.real_loop --runs 5

## Friction calibration against Table 2's open-loop row.
calibrate: $(STAMP)
	$(PY) -m ptss_sim.calibrate

clean:
	rm -rf build install log results .pytest_cache
