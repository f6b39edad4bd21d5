# The two commands of the README. Each creates (or reuses) the virtual environment in .venv.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint figures clean cport cport-figures

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,structural]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/idlemon demo

# the C port's host library (firmware_c/build/host, git-ignored) is built from source before the tests
cport:
	@if command -v gcc >/dev/null; then $(MAKE) -s -C firmware_c host fixed-host; \
	else echo "no gcc (Debian package gcc): the C port's tests will skip"; fi

# three pytest worker processes (pytest-xdist) on the machine's two cores: the bus tests wait on wall-clock time and
# a third worker fills those waits (7 min 44 s against 8 min 6 s with two, from an empty numba cache, measured on
# one quiet clone before the compile lock below; four workers gave 7 min 58 s); each test file in one of them: a
# module fixture is made once (some compile kernels from an empty cache or start a cluster), and a file's tests that
# build the C target never run make at the same time; tests marked timing run alone (tests/workers_plugin.py); a
# numba kernel is compiled by one worker, the others load it (tests/numba_cache_lock.py): 6 min 42 s from empty;
# the files are handed out in the order of the CPU each took when measured, the heaviest first (tests/file_cpu.json:
# `IDLEMON_COMPILE_LOG=FILE make test`, then `.venv/bin/python -m tests.compile_log FILE --write-order`): without it
# the first minute ran half idle, waiting on one kernel's compile (the order alone: 7 min 22 s of tests against
# 7 min 22 s and 7 min 41 s; with the compiles the same day removed, 6 min 20 s; fresh clones)
test: $(STAMP) cport
	$(VENV)/bin/python -m pytest -n 3 --dist loadfile

# the C port on a Cortex-M4F (QEMU): ROM/RAM of the core and instructions per block call
cport-figures: $(STAMP)
	$(PY) firmware_c/gen/target_figures.py

figures: $(STAMP)
	$(VENV)/bin/idlemon figures --out docs/img

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache firmware_c/build
