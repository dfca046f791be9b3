# levr — the two commands: `make demo` and `make test`. Both create .venv (Python 3.12) if needed.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.stamp-install
# pyenv's shim honours .python-version (3.12); a plain python3.12 on PATH works too.
PYTHON312 ?= $(shell command -v python3.12 2>/dev/null || command -v python 2>/dev/null)
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
export HF_HUB_OFFLINE ?= 1
export HF_HUB_DISABLE_TELEMETRY ?= 1
export TOKENIZERS_PARALLELISM ?= false

.PHONY: demo test test-busy bench soak soak-props lint proto models venv clean chromium constraints

venv: $(STAMP)

$(PY):
	@echo "==> [1/3] creating $(VENV) with Python 3.12"
	@$(PYTHON312) -c 'import sys; assert sys.version_info[:2] == (3, 12), f"need Python 3.12, found {sys.version.split()[0]} at {sys.executable}"'
	$(PYTHON312) -m venv $(VENV)
	@set -o pipefail; $(PY) -m pip install --quiet -c constraints.txt pip 2>&1 | { grep -v "^WARNING: Location '.*' is ignored" || true; }

PLUGINS := plugins/lerobot_robot_levr plugins/lerobot_teleoperator_levr plugins/lerobot_env_levr plugins/lerobot_policy_levr_replay
# The LeRobot plugins are separate distributions (LeRobot discovers them by distribution name). Every
# dependency comes at the version constraints.txt pins, so a fresh clone runs what this commit was tested with.
$(STAMP): pyproject.toml constraints.txt $(addsuffix /pyproject.toml,$(PLUGINS)) | $(PY)
	@echo "==> [2/3] installing levr, LeRobot (with a CUDA build of PyTorch: ~6.6 GB) and levr's LeRobot plugins into $(VENV); the first time this takes a few minutes"
	@set -o pipefail; $(PY) -m pip install --quiet --progress-bar off -c constraints.txt -e '.[dev,cluster]' $(addprefix -e ,$(PLUGINS)) 2>&1 \
	  | { grep -v "^WARNING: Location '.*' is ignored" || true; }
	@touch $@
	@echo "==> [2/3] installed"

demo: $(STAMP)
	@echo "==> [3/3] levr demo: sim robot + stand-in Quest → live teleop → render → export → retarget → replay → view/report (about a minute)"
	$(VENV)/bin/levr demo --out demo_out

test: $(STAMP) chromium
	@echo "==> [3/3] the test suite on two workers, a file per worker at a time (about 25 minutes on 2 cores; the slowest tests run real LeRobot CLIs and a Ray cluster)"
	$(PY) -m pytest -q -n 2 --dist loadfile --durations=30 -p no:cacheprovider

# Both commands beside two CPU hogs: what a slower, busier machine of this kind does to them.
test-busy: $(STAMP) chromium
	tools/with-cpu-hogs 2 $(MAKE) --no-print-directory test
	tools/with-cpu-hogs 2 $(MAKE) --no-print-directory demo

# Headless Chromium for the report render test (tests/viz/test_chromium.py): Debian's package,
# installed only when missing and only as root or with password-less sudo; otherwise that test skips.
chromium:
	@command -v chromium >/dev/null 2>&1 || { echo "==> installing Debian's chromium (headless) for the report screenshot test"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; \
	  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then SUDO="sudo -n"; \
	  else echo "chromium is not installed and there is no root/sudo: the report render test will skip"; exit 0; fi; \
	  { $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends chromium >/dev/null; } \
	    || echo "could not install chromium: the report render test will skip"; }

bench: $(STAMP)
	@set -e; for b in benchmarks/b*.py; do echo "== $$b"; $(PY) $$b --quick; done

# Hostile input at volume (≥ 100 000 lines per target), damaged files (≥ 10 000 per reader), the long
# runs (capture at the B1 workload and serve-robot under a 70 Hz client, SOAK_MINUTES each; the full
# soak: make soak SOAK_MINUTES=30), and the property tests' random search.
SOAK_MINUTES ?= 5
soak: $(STAMP) soak-props
	$(PY) benchmarks/b10_fuzz.py
	$(PY) benchmarks/b16_damage.py
	$(PY) benchmarks/b11_soak.py --minutes $(SOAK_MINUTES)
	$(PY) benchmarks/b9_crash.py

# The property tests only, randomised, with LEVR_SOAK_FACTOR (20) times their examples each: `make test`
# draws the same examples every run, so new ones are drawn here. A failure prints its example: add it
# to the test as @example(...) in the next commit (tests/hypothesis_profiles.py).
soak-props: $(STAMP)
	LEVR_HYPOTHESIS=soak $(PY) -m pytest -q -n 2 --dist loadfile -p no:cacheprovider

# Pin what the venv holds now (after a change to pyproject.toml: install, test, then this).
constraints: $(STAMP)
	@{ sed -n '1,3p' constraints.txt; $(PY) -m pip freeze --all --exclude-editable | sort -f; } > constraints.txt.new
	mv constraints.txt.new constraints.txt

lint: $(STAMP)
	$(VENV)/bin/ruff check .

# Regenerate protobuf code from schemas/ (tests/log/test_schemas.py fails when it is stale).
proto: $(STAMP)
	$(PY) -m grpc_tools.protoc -Ischemas --python_out=levr_log/log/pb --pyi_out=levr_log/log/pb schemas/levr.proto

# Regenerate urdf/ from levr_log/models/ (tests/models fails when the committed files are stale).
models: $(STAMP)
	$(PY) -m levr_log.models

clean:
	rm -rf $(VENV) demo_out .pytest_cache .hypothesis
