# The two commands a newcomer needs (see README):
#   make demo   set up, then the tour: 17 of the smoke study's 70 cells, every stage, to the report
#               (profiles/tour.yaml, docs/tour.md), and a check of what it published
#   make test   set up, then the quick test suite (the slow end-to-end group: make test-slow; CI runs both)
# and after them:
#   make smoke  the whole 70-cell smoke study (the embedded default profile), to its report
#   make bases  re-create the shipped tiny bases (bases/) bit for bit, by training them
.PHONY: demo smoke bases test test-slow lint setup setup-demo bench clean rehearsal rehearsal-lock gpu-kit

setup-demo:
	SETUP_SKIP_TEST_PACKAGES=1 scripts/setup.sh

setup:
	scripts/setup.sh

demo: setup-demo
	.venv/bin/graftbench run --profile tour
	.venv/bin/graftbench verify --profile tour --only artifacts

smoke: setup-demo
	.venv/bin/graftbench run --profile smoke

bases: setup-demo
	.venv/bin/python -m graftbench.make_bases --profile smoke

# the quick group on two workers (pytest-xdist): 2 cores is the target machine; each test is
# single-threaded (tests/conftest.py), so two run side by side. The slow group stays serial: its
# session fixtures (a real smoke store) would be built once per worker.
TEST_WORKERS ?= 2

test: setup
	.venv/bin/python -m pytest -m "not slow" -n $(TEST_WORKERS)

test-slow: setup
	.venv/bin/python -m pytest -m slow

# The paper profile rehearsed offline at real sizes on stand-ins (docs/rehearsal.md): writes the
# stand-in hub cache, locks it if no lock is committed, runs to report.pdf, then verifies.
REHEARSAL_HF_HOME ?= $(abspath .graftbench/rehearsal-hub)
REHEARSAL_ENV = HF_HOME=$(REHEARSAL_HF_HOME) HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1

rehearsal: setup-demo
	.venv/bin/graftbench standins $(REHEARSAL_HF_HOME)
	test -f data_hashes/rehearsal.lock.json || $(MAKE) rehearsal-lock
	$(REHEARSAL_ENV) .venv/bin/graftbench run --profile rehearsal
	$(REHEARSAL_ENV) .venv/bin/graftbench verify --profile rehearsal --only artifacts

rehearsal-lock:
	$(REHEARSAL_ENV) .venv/bin/graftbench lock --profile rehearsal --from-cache $(REHEARSAL_HF_HOME)

lint:
	scripts/lint.sh

# A wheelhouse for an offline GPU node whose Python already has torch (docs/gpu-node.md): writes
# dist/gpu-kit/ (the locked closure less torch, torchvision and what the GPU check never imports,
# plus graftbench's own wheels, requirements.txt and install.sh). Needs PyPI, not the .venv;
# GPU_KIT_PLATFORM=manylinux_2_28_aarch64 (say) for another platform's wheels.
gpu-kit:
	"$$(scripts/find-python)" scripts/gpu_kit.py

bench: setup
	.venv/bin/python bench/noop.py
	.venv/bin/python bench/loader.py

clean:
	rm -rf .graftbench results
