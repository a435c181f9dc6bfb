# vs_lightning — one entry point per job. `make help` lists them.
SHELL := /bin/bash
PYTHON_SYS ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip --disable-pip-version-check
SAPIEN_VERSION := 3.0.3
STAMP := $(VENV)/.installed
VK_STAMP := $(VENV)/.vulkan-ok
PYTEST_ARGS ?=
# the default suite runs in two pytest-xdist workers (the machine has 2 cores; a test file stays on
# one worker, so its module-scoped renderers compile their Vulkan pipelines once); TEST_WORKERS=0: serial
TEST_WORKERS ?= 2
XDIST = $(if $(filter 0,$(TEST_WORKERS)),-p no:xdist,-n $(TEST_WORKERS) --dist loadfile)

.PHONY: help install dev test test-cpu-paths test-pipeline test-slow test-all lock clean-venv demo benchmark-shipped bench

help:
	@echo "make install    create $(VENV)/ with pinned deps + the package (editable); CPU Vulkan for SAPIEN"
	@echo "make dev        install + the development tools of pyproject's [dev] extra (ruff)"
	@echo "make test       install if needed, then run the default (fast) test suite"
	@echo "make test-cpu-paths  the fast suite with the math libraries off this CPU's fastest kernels (CPU_PATHS=generic|avx2)"
	@echo "make test-pipeline  the pipeline smoke tests: every dvc stage, and benchmark_weights, at tiny sizes (≈ 4 min; slow-marked)"
	@echo "make test-slow  run the slow tests too"
	@echo "make demo       the main job: dvc repro (render data → train → servo benchmark → report)"
	@echo "make benchmark-shipped  the demo's benchmark and diagnostic for the shipped model → outputs/shipped/report"
	@echo "make bench      speed benchmarks → outputs/bench/bench.json and a table"
	@echo "make lock       regenerate requirements.lock from the current venv"

install: $(STAMP) $(VK_STAMP)

# The venv is rebuilt only when the lock or the project metadata change; otherwise `make install`
# is a no-op that takes well under a second.
#
# One pip pass, no resolver: the lock is the complete, mutually compatible closure (`make lock`
# freezes a resolved venv), so `--no-deps` installs exactly its files without pip re-resolving
# 170 pins against the index. sapien goes in the same pass; --no-deps also keeps out its
# opencv-python requirement (a second cv2 that would shadow opencv-python-headless). `pip check`
# afterwards proves the lock missed nothing (its one expected complaint: sapien's opencv-python).
# Each step prints its seconds: where an install's time goes.
$(STAMP): requirements.lock pyproject.toml
	@t=$$(date +%s); test -x $(PY) || $(PYTHON_SYS) -m venv $(VENV); echo "[install] venv: $$(( $$(date +%s) - t )) s"
	@echo "[install] pinned dependencies (requirements.lock) + sapien==$(SAPIEN_VERSION), one pass ..."
	@t=$$(date +%s); $(PIP) install -q --no-deps -r requirements.lock "setuptools==84.2.1" "wheel==0.45.1" \
		sapien==$(SAPIEN_VERSION) && echo "[install] pip (lock + sapien): $$(( $$(date +%s) - t )) s"
	@t=$$(date +%s); $(PIP) install -q --no-deps --no-build-isolation -e . && \
		echo "[install] this package (editable): $$(( $$(date +%s) - t )) s"
	@t=$$(date +%s); out=$$($(PIP) check 2>&1 | grep -v "^sapien $(SAPIEN_VERSION) requires opencv-python,"); \
		if [ -n "$$out" ]; then echo "[install] requirements.lock misses or mismatches a dependency (run make lock):"; \
		echo "$$out"; exit 1; fi; echo "[install] pip check: $$(( $$(date +%s) - t )) s"
	@$(PY) -c "import importlib.metadata as m, sys; bad=[d for d in ('opencv-python','opencv-contrib-python') if any(x.metadata['Name']==d for x in m.distributions())]; sys.exit('[install] conflicting OpenCV builds installed: %s' % bad) if bad else None"
	@touch $@
	@echo "[install] done."

# CPU rendering: SAPIEN needs a Vulkan device (Mesa >= 24 lavapipe on CPU-only machines).
$(VK_STAMP): $(STAMP) scripts/ensure_vulkan.sh
	@t=$$(date +%s); scripts/ensure_vulkan.sh $(PY) && echo "[install] vulkan check: $$(( $$(date +%s) - t )) s"
	@touch $@

# pytest and import-linter (the import contracts' test) are in the lock (make test needs nothing
# else); pyproject's [dev] extra adds ruff, pinned (read from pyproject.toml: one list). --no-deps:
# the rest is installed already, from the lock.
DEV_REQS = $(PY) -c "import tomllib; print(' '.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['optional-dependencies']['dev']))"
dev: install
	$(PIP) install -q --no-deps $$($(DEV_REQS))

test: install
	$(PY) -m pytest $(XDIST) $(PYTEST_ARGS)

# The fast suite again with torch, oneDNN, MKL, OpenBLAS, NumPy and ONNX Runtime held off this CPU's
# fastest kernels: the floating point another x86-64 machine computes (docs/testing.md). CI runs
# CPU_PATHS=generic. generic: the SSE kernels every x86-64 CPU has, ONNX Runtime's graph
# optimisations off; avx2: an AVX2 CPU without AVX-512, one OpenMP thread.
CPU_PATHS ?= generic
NPY_AVX512 := AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL
CPU_ENV_generic := ATEN_CPU_CAPABILITY=default ONEDNN_MAX_CPU_ISA=SSE41 MKL_ENABLE_INSTRUCTIONS=SSE4_2 \
	OPENBLAS_CORETYPE=Prescott NPY_DISABLE_CPU_FEATURES="SSSE3 SSE41 POPCNT SSE42 AVX F16C FMA3 AVX2 $(NPY_AVX512)" \
	VS_LIGHTNING_TEST_ORT_OPT=0
CPU_ENV_avx2 := ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 \
	OPENBLAS_CORETYPE=Haswell NPY_DISABLE_CPU_FEATURES="$(NPY_AVX512)" OMP_NUM_THREADS=1
test-cpu-paths: install
	@$(if $(CPU_ENV_$(CPU_PATHS)),true,echo "CPU_PATHS=$(CPU_PATHS): expected generic or avx2"; exit 2)
	$(CPU_ENV_$(CPU_PATHS)) PYTHONPATH="$(CURDIR)/tests/cpu_paths$${PYTHONPATH:+:$$PYTHONPATH}" \
		$(PY) -m pytest $(XDIST) $(PYTEST_ARGS)

test-pipeline: install
	$(PY) -m pytest -m slow tests/test_pipeline.py $(PYTEST_ARGS)

test-slow: install
	$(PY) -m pytest -m slow $(PYTEST_ARGS)

test-all: install
	$(PY) -m pytest -m "slow or not slow" $(PYTEST_ARGS)

lock:
	@{ echo "# Exact, mutually compatible versions installed by \`make install\` (Python 3.11, x86_64)."; \
	   echo "# Regenerate with \`make lock\` after changing dependencies in pyproject.toml."; \
	   echo "# sapien==$(SAPIEN_VERSION) is installed separately with --no-deps (see Makefile / README: one cv2 only)."; \
	   $(PIP) freeze --exclude-editable | grep -viE '^(sapien|vs.lightning)=='; } > requirements.lock.new
	mv requirements.lock.new requirements.lock

clean-venv:
	rm -rf $(VENV)

# The main job. DVC runs each stage with `python` from the venv (PATH below); a second
# `make demo` with nothing changed reports every stage up to date.
demo: install
	@start=$$(date +%s); \
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(VENV)/bin/dvc repro; \
	status=$$?; end=$$(date +%s); \
	if [ $$status -ne 0 ]; then exit $$status; fi; \
	echo; cat outputs/report/report.md; \
	echo "make demo: pipeline wall time $$((end - start)) s"

# The shipped model (src/vs_lightning/weights) on the pipeline's own episodes and views: its
# evaluate and diagnose stages' commands with params.yaml's values, the CNN only (≈ 4-5 min on the
# 2-core machine); resumes after a kill. Any checkpoint: python -m vs_lightning.benchmark_weights ckpt=PATH
benchmark-shipped: install
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(PY) -m vs_lightning.benchmark_weights ckpt=shipped out_dir=outputs/shipped

# BENCH_ARGS: e.g. "--only decode data" (the cold-loader sections) or "--quick"
BENCH_ARGS ?=
bench: install
	PATH="$(CURDIR)/$(VENV)/bin:$$PATH" $(PY) benchmarks/run_all.py --out outputs/bench/bench.json $(BENCH_ARGS)
