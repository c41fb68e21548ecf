# One-command set-up: every target creates .venv with the pinned dependencies if missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench compare clean

$(STAMP): requirements.txt requirements-ros-pypi.txt requirements-test.txt setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet setuptools==79.0.1
	$(PY) -m pip install --quiet -r requirements-ros-pypi.txt -r requirements-test.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m sganvo_ros.ros.demo --out demo_out

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check .

bench: $(STAMP)
	$(PY) bench/inference_speed.py
	$(PY) bench/synth_speed.py
	$(PY) bench/node_latency.py
	$(PY) bench/odometer_stages.py

compare: $(STAMP)
	$(PY) bench/compare.py

clean:
	rm -rf $(VENV) build install log
