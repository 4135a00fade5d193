# The two commands a newcomer needs (see README):
#   make demo   set up, then run the main job on the embedded default (smoke profile)
#   make test   set up, then run the test suite (the slow end-to-end group: make test-slow; CI runs both)
.PHONY: demo test test-slow lint setup setup-demo bench clean

setup-demo:
	SETUP_SKIP_TEST_PACKAGES=1 scripts/setup.sh

setup:
	scripts/setup.sh

demo: setup-demo
	.venv/bin/graftbench run --profile smoke

test: setup
	.venv/bin/python -m pytest -m "not slow"

test-slow: setup
	.venv/bin/python -m pytest -m slow

lint:
	scripts/lint.sh

bench: setup
	.venv/bin/python bench/noop.py
	.venv/bin/python bench/loader.py

clean:
	rm -rf .graftbench results
