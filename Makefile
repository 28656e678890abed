# Set-up-and-go targets. Each installs into .venv first when needed (a fresh machine has nothing).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export OMP_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: install demo test bench lint clean

install: $(STAMP)

# constraints.txt pins the exact builds of this set-up (torch: the CPU wheel); pyproject.toml only has floors.
$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -c constraints.txt -e ".[rl,dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/impact-gym demo --out results/demo

test: $(STAMP)
	$(BIN)/ruff check impact_gym baselines agents tests benchmarks docs
	$(BIN)/python -m pytest -n 2 tests

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_env.py
	$(BIN)/python benchmarks/bench_controllers.py
	$(BIN)/python benchmarks/bench_training.py
	$(BIN)/python benchmarks/bench_render.py

lint: $(STAMP)
	$(BIN)/ruff check impact_gym baselines agents tests benchmarks docs

clean:
	rm -rf $(VENV) results .pytest_cache
