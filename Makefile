# The two commands of the README: `make demo` flies a SITL mission end to end,
# `make test` runs lint, format check, strict mypy and the test suite.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-ardusub test-web bench reproduce reliability clean

$(STAMP): pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[tools,test]'
	# MAVProxy, for the tests that put it between the autopilot and the service, without its
	# GUI dependencies (OpenCV, VTK: 800 MB): headless it needs pymavlink and pyserial only.
	$(BIN)/python -m pip install --quiet --no-deps 'mavproxy==1.8.75' 'pyserial>=3.5,<4'
	# The project's bytecode, as a regular install has it (the generated MAVLink dialect is
	# 500 kB of source: compiled at every import where PYTHONDONTWRITEBYTECODE is set).
	$(BIN)/python -m compileall -q guidance sitl
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/guidance demo --out out/demo

reproduce: $(STAMP)
	$(BIN)/guidance reproduce --out out/reproduce --beyond

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/pytest

# The real-autopilot tier: a real ArduSub SITL named by ARDUSUB_SITL (a launcher or the
# binary), else ../shared/ardusub/run-ardusub when it is there.
ARDUSUB_SITL ?= $(wildcard ../shared/ardusub/run-ardusub)
test-ardusub: $(STAMP)
	@if [ -z "$(ARDUSUB_SITL)" ]; then \
	  echo "make test-ardusub needs an ArduSub SITL: build ArduPilot's (git clone" \
	       "https://github.com/ArduPilot/ardupilot; ./waf configure --board sitl; ./waf sub)" \
	       "and run: make test-ardusub ARDUSUB_SITL=path/to/build/sitl/bin/ardusub" \
	       "ARDUSUB_DEFAULTS=path/to/Tools/autotest/default_params/sub.parm"; exit 2; fi
	rm -f out/ardusub/figures.jsonl
	ARDUSUB_SITL="$(abspath $(ARDUSUB_SITL))" $(BIN)/pytest tests/ardusub -s --durations=25

# The browser tier: headless Chromium on the live page of `guidance web` while a stub
# mission flies; it saves docs/web.png.
CHROMIUM ?= /usr/bin/chromium
CHROMEDRIVER ?= /usr/bin/chromedriver
test-web: $(STAMP)
	@if [ ! -x "$(CHROMIUM)" ] || [ ! -x "$(CHROMEDRIVER)" ]; then \
	  echo "make test-web needs Chromium and its driver ($(CHROMIUM), $(CHROMEDRIVER)):" \
	       "apt-get install -y chromium chromium-driver"; exit 2; fi
	$(BIN)/pytest tests/web --durations=5

reliability: $(STAMP)
	$(BIN)/pytest tests/test_reliability_*.py -s
	$(BIN)/python tests/reliability_report.py

bench: $(STAMP)
	ARDUSUB_SITL="$(if $(ARDUSUB_SITL),$(abspath $(ARDUSUB_SITL)))" $(BIN)/python benchmarks/run_all.py

clean:
	rm -rf $(VENV) out .mypy_cache .pytest_cache .ruff_cache .hypothesis
