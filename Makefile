# The two commands: `make run` and `make test`. Both set up .venv first if needed.
PYTHON_311 ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup test-setup run test lint bench clean

JS_DIR := test/js
JS_STAMP := $(JS_DIR)/node_modules/.package-lock.json

# What `make run` needs: Python only.
setup: $(STAMP)

# What the tests need besides: the live-view test's Foxglove client (Node.js 20 and npm).
test-setup: setup $(JS_STAMP)

# The exact versions of the lock.
$(JS_STAMP): $(JS_DIR)/package.json $(JS_DIR)/package-lock.json
	cd $(JS_DIR) && npm ci --no-audit --no-fund
	touch $(JS_STAMP)

$(STAMP): requirements.txt setup.py package.xml
	test -x $(PY) || $(PYTHON_311) -m venv $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt
	GEAR_KINEMATICS_VENV_INSTALL=1 $(PY) -m pip install --disable-pip-version-check -q \
		--no-deps --no-build-isolation --use-pep517 -e .
	touch $(STAMP)

# The main job: the node on the embedded Table 2 geometry, generate mode, recording into
# recordings/<timestamp>/ and serving the live view on FOXGLOVE_PORT, until Ctrl-C. The node
# runs as the terminal's foreground job, so Ctrl-C is the node's alone: it finishes the
# recording and says where it is, and make ends with the node's status (0).
FOXGLOVE_PORT ?= 8765
RECORDINGS ?= recordings
run: setup
	@$(PY) -m gear_kinematics.cli.foreground $(PY) -m gear_kinematics.ros.node --ros-args \
		-p record_path:=$(RECORDINGS)/$$(date +%Y%m%d-%H%M%S) -p foxglove_port:=$(FOXGLOVE_PORT)

lint: setup
	$(VENV)/bin/ruff check gear_kinematics test bench setup.py
	$(VENV)/bin/mypy

test: test-setup lint
	$(PY) -m pytest -q -n 2 test

bench: setup
	$(PY) bench/bench_solve.py
	$(PY) bench/bench_wire.py
	$(PY) bench/bench_node.py --rounds 3
	$(PY) bench/bench_node.py --capacity
	$(PY) bench/bench_node.py --hot 2000
	$(PY) bench/bench_recorder.py
	$(PY) bench/bench_analyze.py
	$(PY) bench/bench_soak.py
	$(PY) bench/bench_tolerance.py
	$(PY) bench/bench_foxglove.py

clean:
	rm -rf build install log .pytest_cache .mypy_cache .ruff_cache
