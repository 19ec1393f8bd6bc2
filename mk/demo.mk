# The main job and the bench's own tests (SPEC sections 9 and 11).
#
#   make demo        RIST, HVT and EDT with the firmware core in the loop (in-process
#                    transport): plots, an MP4 per scenario (headless: EGL, else OSMesa),
#                    build/demo/<timestamp>/report.md; prints a summary table and, as its
#                    last line, the output folder (build/demo/latest links to the newest).
#                    DEMO_OUT=DIR writes there instead.
#   make campaign    200-seed RIST campaign, local process pool, 2 workers
#                    (CAMPAIGN_SCN, CAMPAIGN_RUNS, CAMPAIGN_WORKERS, CAMPAIGN_EXECUTOR
#                    override; e.g. CAMPAIGN_EXECUTOR=dask://HOST:8786)
#   make push-sweep  largest recoverable 0.02 s torso push in +x and -x (bisection),
#                    against build/physical_limit.json when it exists
#   make test-bench  CLI and runner tests (part of make test)

DEMO_OUT          ?=
CAMPAIGN_SCN      ?= tests/scenarios/rist.toml
CAMPAIGN_RUNS     ?= 200
CAMPAIGN_WORKERS  ?= 2
CAMPAIGN_EXECUTOR ?= local
CAMPAIGN_OUT      ?= $(BUILD)/campaign/$(basename $(notdir $(CAMPAIGN_SCN)))

.PHONY: campaign push-sweep test-bench
TEST_TARGETS += test-bench

demo: setup core
	$(PY) -m sim_bridge demo $(if $(DEMO_OUT),--out $(DEMO_OUT))

campaign: setup core
	$(PY) -m sim_bridge campaign $(CAMPAIGN_SCN) --runs $(CAMPAIGN_RUNS) \
	  --workers $(CAMPAIGN_WORKERS) --executor $(CAMPAIGN_EXECUTOR) --out $(CAMPAIGN_OUT)

push-sweep: setup core
	$(PY) -m sim_bridge push-sweep tests/scenarios/push.toml --out $(BUILD)/push_sweep

test-bench: setup core
	$(PY) -m pytest -q tests/py/test_cli.py tests/py/test_runner.py

# Physical push limit by trajectory optimisation (tools/physical_limit.py, about 2 min);
# push-sweep reads build/physical_limit.json for its ratios.
.PHONY: physical-limit
physical-limit: setup
	$(PY) tools/physical_limit.py --json $(BUILD)/physical_limit.json
