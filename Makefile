# The two commands a fresh clone needs: `make all` and `make test` (`make test-fast` while you work).
# Each sets up .venv on first use, from the versions pinned in requirements.lock.

PYTHON  ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
PIPE    := $(BIN)/pipeline
LOCK    := requirements.lock
CORPUS  ?=
MAPS    ?=
WAREHOUSE ?= warehouse
STAGE   ?=
ARGS    ?=
STAGES  := ingest world extract cluster graph model evaluate

# `make lock` and `make test-oldest` resolve with uv, itself pinned, in a tools venv.
UV_VERSION := 0.13.15
TOOLS   := .tools
UV      := $(TOOLS)/bin/uv
# What the lock holds besides pyproject's dependencies and its `test` extra: the
# installer and the build backend, so an install never fetches an unpinned one.
LOCK_EXTRA := pip 'setuptools>=77'
LATEST  := .venv-latest
OLDEST  := .venv-oldest

corpus_opt = $(if $(CORPUS),--corpus $(CORPUS))
maps_opt = $(foreach d,$(MAPS),--maps $(d))
ifdef FORCE
force_opt = --force
endif

.PHONY: all test test-fast bench view status gc clean lock test-latest test-oldest q2ded arena $(STAGES)

all: $(VENV)/.ready
	$(PIPE) run $(if $(CORPUS),--corpus $(CORPUS),--embedded) $(maps_opt) --warehouse $(WAREHOUSE) $(ARGS)

$(STAGES): $(VENV)/.ready
	$(PIPE) run $@ $(corpus_opt) $(maps_opt) --warehouse $(WAREHOUSE) $(force_opt) $(ARGS)

test: $(VENV)/.ready
	$(BIN)/python -m pytest $(ARGS)

# The suite without the tests marked slow (a real server, Dask, whole-pipeline runs).
test-fast: $(VENV)/.ready
	$(BIN)/python -m pytest -m "not slow" $(ARGS)

# A real Quake II server for the arena and its tests: Debian's yamagi-quake2-core from the
# contrib component of this machine's archive (root; does nothing when it is installed).
q2ded:
	sh scripts/install-q2ded.sh

# The models' bots in game (opt-in, never part of `make all`): Table 1 and humanness.
arena: $(VENV)/.ready
	$(PIPE) run arena $(if $(MAPS),$(maps_opt),--maps ../shared/maps) $(corpus_opt) --warehouse $(WAREHOUSE) $(force_opt) $(ARGS)

bench: $(VENV)/.ready
	$(BIN)/python -m bench $(ARGS)

view: $(VENV)/.ready
	@test -n "$(STAGE)" || { echo "usage: make view STAGE=<$(STAGES)>"; exit 2; }
	$(PIPE) view $(STAGE) --warehouse $(WAREHOUSE) $(ARGS)

status: $(VENV)/.ready
	$(PIPE) status --warehouse $(WAREHOUSE)

gc: $(VENV)/.ready
	$(PIPE) gc --warehouse $(WAREHOUSE)

# Exactly the locked versions (hash-checked, no resolver), then the project itself
# without build isolation, so its build backend is the locked setuptools too.
# A changed lock rebuilds the venv from nothing: no package of an old lock stays.
$(VENV)/.ready: $(LOCK) pyproject.toml
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --require-hashes --no-deps -r $(LOCK)
	PYTHONWARNINGS=ignore $(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/python -m pip check
	touch $@

$(UV):
	$(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/python -m pip install --quiet uv==$(UV_VERSION)

# Regenerate the lock from pyproject.toml's ranges after changing a dependency (pins
# still allowed are kept); `make lock UPGRADE=1` moves every pin to today's releases.
lock: $(UV)
	printf '%s\n' $(LOCK_EXTRA) | $(UV) pip compile pyproject.toml - --extra test \
	    --universal --python-version 3.11 --fork-strategy fewest --generate-hashes \
	    --custom-compile-command "make lock" --quiet $(if $(UPGRADE),--upgrade) -o $(LOCK)

# The suite against the newest releases the ranges allow (no lock), in a throwaway venv.
test-latest:
	rm -rf $(LATEST)
	$(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip
	$(LATEST)/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '.[test]'
	$(LATEST)/bin/python -m pip freeze --exclude-editable | tr '\n' ' '; echo
	Q2_UNLOCKED=1 $(LATEST)/bin/python -m pytest -p no:cacheprovider $(ARGS)

# The suite against the oldest versions pyproject.toml claims (its lower bounds).
test-oldest: $(UV)
	rm -rf $(OLDEST)
	$(UV) venv --quiet --python $(PYTHON) $(OLDEST)
	echo 'setuptools>=77' | $(UV) pip compile pyproject.toml - --extra test --quiet \
	    --resolution lowest-direct --python $(OLDEST)/bin/python -o $(OLDEST)/lock.txt
	VIRTUAL_ENV=$(OLDEST) $(UV) pip install --quiet -r $(OLDEST)/lock.txt
	VIRTUAL_ENV=$(OLDEST) $(UV) pip install --quiet --no-deps --no-build-isolation -e .
	VIRTUAL_ENV=$(OLDEST) $(UV) pip freeze --exclude-editable | tr '\n' ' '; echo
	Q2_UNLOCKED=1 $(OLDEST)/bin/python -m pytest -p no:cacheprovider $(ARGS)

clean:
	rm -rf $(VENV) $(LATEST) $(OLDEST) $(TOOLS) .pytest_cache .hypothesis
