# Two entry points on a fresh machine: `make demo` (main job, small budget) and `make test`.
# Both create .venv and install everything on first use.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= osmesa

.PHONY: demo test bench system-deps clean

# Debian's software OpenGL for offscreen rendering (headless CPU machines).
system-deps:
	@ldconfig -p | grep -q libOSMesa || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && apt-get install -y -qq libosmesa6; \
	  else echo "install libosmesa6 (sudo apt-get install libosmesa6) for offscreen video" >&2; fi; }

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

# The main job at a small budget: the shipped prior on one of its tasks (video), its S on an unseen lift task,
# then fine-tuned there until it solves it (det S >= 0.8 with the object lifted) or 120 iterations (resumable),
# evaluated, plotted and rendered.
DEMO_RUN ?= runs/demo-finetune-duck
DEMO_TASK ?= duck-lift
demo: $(STAMP) system-deps
	$(VENV)/bin/myodex priors
	$(VENV)/bin/myodex render myodex14 --task airplane-fly1 --out out/demo_prior_airplane-fly1.mp4
	$(VENV)/bin/myodex eval myodex14 --tasks $(DEMO_TASK)
	$(VENV)/bin/myodex finetune --prior myodex14 --task $(DEMO_TASK) --reset-action-mean --iterations 120 --eval-every 10 --eval-episodes 1 --stop-at-success 0.8 --stop-at-lifted-success 0.5 --run-dir $(DEMO_RUN)
	$(VENV)/bin/myodex eval $(DEMO_RUN) --tasks $(DEMO_TASK)
	$(VENV)/bin/myodex plot $(DEMO_RUN) --out out/demo_curves.png
	$(VENV)/bin/myodex render $(DEMO_RUN) --task $(DEMO_TASK) --out out/demo_finetuned_$(DEMO_TASK).mp4

test: $(STAMP) system-deps
	$(PY) -m pytest -q --durations=10

bench: $(STAMP)
	$(PY) benchmarks/env_throughput.py
	$(PY) benchmarks/train_throughput.py

clean:
	rm -rf $(VENV) out
