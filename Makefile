# The two commands of the README. Both create .venv when it is missing or older
# than pyproject.toml, install the package editable with its test extra, then run.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
RESULTS ?= results

.PHONY: run test bench diagrams clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

run: $(STAMP)
	$(BIN)/cdpr-drake run --output $(RESULTS)

test: $(STAMP)
	$(BIN)/lint-imports
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/cdpr-drake bench --output $(RESULTS)/bench

# The block diagrams of the example scenarios, and the README's screenshot of the 3-D replay
# (the paper's scenario at t = 2 s; needs Chromium).
diagrams: $(STAMP)
	$(BIN)/cdpr-drake diagrams --output diagrams
	$(BIN)/cdpr-drake simulate paper_section6 --quiet --output $(RESULTS)/readme_replay
	$(BIN)/cdpr-drake replay $(RESULTS)/readme_replay --screenshot diagrams/replay.png --at 2

clean:
	rm -rf $(VENV) $(RESULTS) .pytest_cache
