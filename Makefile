# make test: install into .venv from the lock and run ruff, mypy and pytest (make test-fast: the tests under a minute).
# make demo: install from the lock and run the main job on the bundled simulation (writes demo-out/).
# make docs: the HTML documentation in docs/_build/html, from docs/*.md and the docstrings (a warning fails it).
# make lock: re-resolve requirements.lock.txt after editing pyproject.toml (make lock-upgrade: newest versions).
# make test-latest: the whole suite on the newest versions pyproject.toml allows, in .venv-latest (not in CI).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock.txt
# The lock's build tools (installed without build isolation, so that they too come from the lock).
BUILD_REQS := 'setuptools>=68' wheel pip
UV_VERSION := 0.13.15
TOOLS := .venv-tools
EXTRAS := test,robots,xacro,docs
DEMO_OUT ?= demo-out
export MUJOCO_GL ?= egl
# uv must not fetch a Python of its own: it resolves for 3.10-3.13 from the markers alone.
export UV_PYTHON_DOWNLOADS := never

.PHONY: test test-fast test-latest demo bench docs system lock lock-upgrade lock-check clean

# Headless rendering needs Mesa's EGL (llvmpipe on the CPU); install it where missing.
system:
	@if ! ldconfig -p | grep -q libEGL_mesa; then \
		echo "installing Mesa EGL for headless rendering"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
			libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 >/dev/null; \
	fi

# The lock records the hash of the pyproject.toml it was resolved from.
lock-check:
	@want=$$(sha256sum pyproject.toml | cut -d' ' -f1); \
	if ! grep -qx "# pyproject.toml sha256: $$want" $(LOCK); then \
		echo "$(LOCK) is stale: pyproject.toml changed since it was locked; run 'make lock' and commit both" >&2; \
		exit 1; \
	fi

$(STAMP): pyproject.toml $(LOCK)
	@$(MAKE) --no-print-directory lock-check system
	rm -rf $(VENV)
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --require-hashes -r $(LOCK)
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

test: lock-check $(STAMP)
	$(BIN)/ruff check src tests bench examples
	$(BIN)/mypy
	$(BIN)/pytest

test-fast: lock-check $(STAMP)
	$(BIN)/pytest -m "not slow"

demo: lock-check $(STAMP)
	$(BIN)/vfsensor demo --out $(DEMO_OUT)

bench: lock-check $(STAMP)
	$(BIN)/python bench/run.py

# Sphinx from the lock (the docs extra); -E re-reads every page and docstring, so that -W sees every warning.
docs: lock-check $(STAMP)
	$(BIN)/sphinx-build -W --keep-going -E -q -b html docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

# The locking tool, at a pinned version, in a venv of its own.
$(TOOLS)/bin/uv:
	$(PY) -m venv $(TOOLS)
	$(TOOLS)/bin/pip install -q uv==$(UV_VERSION)

# One universal file (Python 3.10-3.13, every platform) with hashes and no index URL, so that it installs
# through whatever index or mirror the machine's pip uses. Kept pins stay; lock-upgrade takes the newest.
lock lock-upgrade: $(TOOLS)/bin/uv
	printf '%s\n' $(BUILD_REQS) | $(TOOLS)/bin/uv pip compile pyproject.toml - --all-extras --universal \
		--python-version 3.10 --generate-hashes --no-emit-index-url --custom-compile-command 'make lock' \
		$(if $(filter lock-upgrade,$@),--upgrade) -o $(LOCK).new
	{ echo "# pyproject.toml sha256: $$(sha256sum pyproject.toml | cut -d' ' -f1)"; cat $(LOCK).new; } > $(LOCK)
	rm -f $(LOCK).new

# The newest versions pyproject.toml allows, resolved today: upstream breakage shows here before users meet it.
test-latest: system
	rm -rf .venv-latest
	$(PY) -m venv .venv-latest
	.venv-latest/bin/pip install -q --upgrade pip
	.venv-latest/bin/pip install -q --upgrade -e '.[$(EXTRAS)]'
	.venv-latest/bin/pip freeze --exclude-editable > .venv-latest/versions.txt
	@echo "versions: .venv-latest/versions.txt"
	.venv-latest/bin/ruff check src tests bench examples
	.venv-latest/bin/mypy
	.venv-latest/bin/pytest

clean:
	rm -rf $(VENV) .venv-latest $(TOOLS) $(DEMO_OUT)
