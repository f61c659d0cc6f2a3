# teachrepeat — the two commands a newcomer runs are `make demo` and `make test`.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
SEED    ?= 1
OUT     := demo-out

.PHONY: install lock demo test firmware-deps bench bench-quick families faults clean

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

lock: install  # pin what the venv has now (after e.g. pip install -U numpy in it); review, then rerun make bench
	{ sed -n '/^#/p' constraints.txt; $(BIN)/pip freeze --exclude-editable; } > constraints.txt.new && mv constraints.txt.new constraints.txt

demo: install
	rm -rf $(OUT) && mkdir -p $(OUT)  # the demo's own scratch folder: every command refuses to write over a file
	$(BIN)/teachrepeat record --sim --seed $(SEED) --out $(OUT)/waypoints.csv
	$(BIN)/teachrepeat spline $(OUT)/waypoints.csv --out $(OUT)/path.csv
	$(BIN)/teachrepeat repeat --sim --seed $(SEED) --path $(OUT)/path.csv --log $(OUT)/run.csv
	$(BIN)/teachrepeat report $(OUT)/run.csv --path $(OUT)/path.csv --json $(OUT)/report.json --figure $(OUT)/report.png

test: install firmware-deps  # bytecode cached even where PYTHONDONTWRITEBYTECODE is set: the suite starts the CLI
	# in many processes, and each would compile the package again (~0.1 s of CPU each; __pycache__ is ignored by git)
	env -u PYTHONDONTWRITEBYTECODE $(BIN)/python -m pytest

# The firmware tests' Debian packages and build, once, before pytest starts: two xdist workers each
# running apt-get from a fixture had one fail on apt's lock. Where apt is not possible (or fails),
# the firmware tests skip with one line saying what is missing (tests/firmware/conftest.py).
firmware-deps:
	@if ./firmware/install-deps.sh; then $(MAKE) -s -C firmware all harness host-tools; \
	else echo "make test: the firmware's packages are not installed (above): its tests will skip"; fi

bench: install
	$(BIN)/python -m bench

bench-quick: install  # the route x rover family on 4 routes, 1 seed (minutes, not the full run's tens of minutes)
	$(BIN)/python -m bench.families --quick

families: install
	$(BIN)/python -m bench families

faults: install
	$(BIN)/python -m bench.faults
	$(BIN)/python -m bench.gnss_faults

clean:
	rm -rf $(OUT) .pytest_cache
