# The two commands a fresh clone needs: `make all` and `make test`.
# Each sets up .venv on first use.

PYTHON  ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
PIPE    := $(BIN)/pipeline
CORPUS  ?=
WAREHOUSE ?= warehouse
STAGE   ?=
ARGS    ?=
STAGES  := ingest extract cluster graph model evaluate

corpus_opt = $(if $(CORPUS),--corpus $(CORPUS))
ifdef FORCE
force_opt = --force
endif

.PHONY: all test bench view status gc clean $(STAGES)

all: $(VENV)/.ready
	$(PIPE) run $(if $(CORPUS),--corpus $(CORPUS),--embedded) --warehouse $(WAREHOUSE) $(ARGS)

$(STAGES): $(VENV)/.ready
	$(PIPE) run $@ $(corpus_opt) --warehouse $(WAREHOUSE) $(force_opt) $(ARGS)

test: $(VENV)/.ready
	$(BIN)/python -m pytest $(ARGS)

bench: $(VENV)/.ready
	$(BIN)/python -m bench $(ARGS)

view: $(VENV)/.ready
	@test -n "$(STAGE)" || { echo "usage: make view STAGE=<$(STAGES)>"; exit 2; }
	$(PIPE) view $(STAGE) --warehouse $(WAREHOUSE) $(ARGS)

status: $(VENV)/.ready
	$(PIPE) status --warehouse $(WAREHOUSE)

gc: $(VENV)/.ready
	$(PIPE) gc --warehouse $(WAREHOUSE)

$(VENV)/.ready: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
