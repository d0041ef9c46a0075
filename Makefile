# The two commands of the README. Both create .venv when it is missing or older
# than pyproject.toml, install the package editable with its test extra, then run.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
RESULTS ?= results

.PHONY: run test bench diagrams docs clean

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

# The block diagrams of the example scenarios, the README's table of the blocks' ports, and
# the README's screenshot of the 3-D replay (the paper's scenario at t = 2 s; needs Chromium).
diagrams: $(STAMP)
	$(BIN)/cdpr-drake diagrams --output diagrams --update-readme README.md
	$(BIN)/cdpr-drake simulate paper_section6 --quiet --output $(RESULTS)/readme_replay
	$(BIN)/cdpr-drake replay $(RESULTS)/readme_replay --screenshot diagrams/replay.png --at 2

# Every committed figure and table that the code computes (the tests compare them with today's
# computation, the tunnel tests' criterion table apart): the README's
# results, balance, rig-design and survivability tables (and docs/model.md's copy of the last),
# the tunnel tests' derivative, polar and criterion tables (and the polar figure),
# the analysis figures of docs/figures (each PNG records the command below that draws it), the
# block diagrams and the replay screenshot.
WIND_OFF := wind=!ConstantWind {force: [0, 0, 0], moment: [0, 0, 0]}
docs: diagrams
	$(BIN)/cdpr-drake run --quick --output $(RESULTS)/docs_run --update-readme README.md
	$(BIN)/cdpr-drake faults --output $(RESULTS)/faults --update README.md --update docs/model.md
	$(BIN)/python examples/rig_design.py --output docs/figures --update-readme README.md
	$(BIN)/cdpr-drake linearize --set '$(WIND_OFF)' --output docs/figures
	$(BIN)/cdpr-drake map --criteria stiffness min_tension --pitch-deg -45.0 45.0 \
	    --rpy-deg 0.0 0.0 0.0 --points 41 --output docs/figures
	$(BIN)/cdpr-drake tunnel-test forced_pitch --output $(RESULTS)/tunnel_tests/forced_pitch --update-readme README.md
	$(BIN)/cdpr-drake tunnel-test pitch_polar --output $(RESULTS)/tunnel_tests/pitch_polar --update-readme README.md
	$(BIN)/cdpr-drake tunnel-test forced_pitch --study --output $(RESULTS)/tunnel_tests/criterion_study --update-readme README.md

clean:
	rm -rf $(VENV) $(RESULTS) .pytest_cache
