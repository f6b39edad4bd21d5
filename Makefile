# The two commands of the README. Each creates (or reuses) the virtual environment in .venv.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint figures clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,structural]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/idlemon demo

test: $(STAMP)
	$(VENV)/bin/python -m pytest

figures: $(STAMP)
	$(VENV)/bin/idlemon figures --out docs/img

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
