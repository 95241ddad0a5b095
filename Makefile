# The two commands a user needs: `make demo` and `make test`.
# Both set the workspace up first (idempotent: a warm run skips straight on).
SHELL := /bin/bash
PYTEST_ARGS ?=

.PHONY: setup demo lint test bench clean

setup:
	@tools/setup.sh

demo: setup
	@source tools/env.sh && python tools/demo.py

# ruff (pyflakes, isort, docstrings on public names: ruff.toml), then mypy (mypy.ini)
lint: setup
	@source tools/env.sh && ruff check . && mypy

# lint first; the real-time fault-injection tests (marker `alone`) run after the rest, on an otherwise idle machine
test: setup lint
	@source tools/env.sh && python -m pytest -n 2 --dist loadfile -m "not alone" $(PYTEST_ARGS) && \
		python -m pytest -p no:xdist -m alone $(PYTEST_ARGS)

bench: setup
	@source tools/env.sh && for b in bench/*.py; do echo "== $$b"; python $$b || exit 1; done

clean:
	rm -rf build install log .venv .pytest_cache
