# Quick start: `make reproduce` (the paper's experiment) and `make test` (the suite).
# Both create .venv on first use and install the project into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: reproduce test test-install test-slow test-range bench install clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# Reinstalled whenever pyproject.toml changes.
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

install: $(VENV)/.installed

reproduce: install
	$(BIN)/pursuit-bench reproduce

# One worker per core, up to 4 (pytest-xdist); its times: docs/performance.md, "The test suite".
test: install
	$(BIN)/python -m pytest -q --numprocesses auto --maxprocesses 4

# The built wheel, plain-installed into a fresh venv outside the repository, used from
# outside it (about a minute): tests/packaging/test_fresh_install.py.
test-install: install
	$(BIN)/python -m pytest -q -m install tests/packaging

# Tests too slow for `make test` (the engine compiled afresh with numba's bounds checks).
test-slow: install
	$(BIN)/python -m pytest -q -m slow

# The conformance suite against the oldest and the newest supported PettingZoo and Gymnasium
# (README, the "Supported:" paragraph), each in its own venv, .venv-pz-oldest and .venv-pz-newest.
RANGE_TESTS := tests/pursuit_env/test_conformance.py tests/pursuit_env/test_npred_conformance.py tests/pursuit_env/test_seeding.py \
	tests/pursuit_env/test_bad_input.py
RANGE_oldest := pettingzoo==1.24.0 gymnasium==0.28.1
RANGE_newest := pettingzoo==1.28.0 gymnasium==1.4.0

.venv-pz-%/.installed: pyproject.toml
	$(PYTHON) -m venv .venv-pz-$*
	.venv-pz-$*/bin/python -m pip install --quiet --upgrade pip
	.venv-pz-$*/bin/python -m pip install --quiet -e ".[human]" pytest hypothesis $(RANGE_$*)
	touch $@

test-range: .venv-pz-oldest/.installed .venv-pz-newest/.installed
	for venv in .venv-pz-oldest .venv-pz-newest; do \
		$$venv/bin/python -c 'import pettingzoo, gymnasium; print(f"{pettingzoo.__version__=} {gymnasium.__version__=}")' && \
		SDL_VIDEODRIVER=dummy $$venv/bin/python -m pytest -q $(RANGE_TESTS) || exit 1; \
	done

bench: install
	$(BIN)/python benchmarks/env_speed.py

# Other MARL libraries training on the game (tests/integrations, docs/integrations.md): two
# venvs, as the clients' pins do not co-install (AgileRL wants PettingZoo < 1.27 and its own
# tensordict), built from the pinned requirements files; the project is reinstalled from the
# working tree on every run (not editable, as a user installs it). On 2 cores: 5-10 min
# from scratch (the venvs' builds; 5 min with an empty pip cache, 10 on a loaded machine),
# 2-3.5 min warm (docs/integrations.md).
INTEG_CLIENTS := clients agilerl
# What each venv must import: a broken install fails here instead of skipping its tests.
INTEG_IMPORTS_clients := torch, supersuit, stable_baselines3, tianshou, torchrl, benchmarl, ray.rllib
INTEG_IMPORTS_agilerl := torch, agilerl.algorithms

.PHONY: test-integrations clean-integrations
.PRECIOUS: .venv-integ-%/.installed

.venv-integ-%/.installed: tests/integrations/requirements-%.txt pyproject.toml
	rm -rf .venv-integ-$*
	$(PYTHON) -m venv .venv-integ-$*
	.venv-integ-$*/bin/python -m pip install --quiet --upgrade pip
	.venv-integ-$*/bin/python -m pip install --quiet -r tests/integrations/requirements-$*.txt .
	touch $@

test-integrations: $(INTEG_CLIENTS:%=test-integrations-%)

# One venv's run, e.g. make test-integrations-agilerl.
test-integrations-%: .venv-integ-%/.installed
	.venv-integ-$*/bin/python -m pip install --quiet --no-deps --force-reinstall .
	.venv-integ-$*/bin/python -W ignore -c "import $(INTEG_IMPORTS_$*)"
	.venv-integ-$*/bin/pytest -q tests/integrations

clean-integrations:
	rm -rf $(INTEG_CLIENTS:%=.venv-integ-%)

clean:
	rm -rf $(VENV) .venv-pz-oldest .venv-pz-newest results
