# pp-r2r: `make data` installs into .venv and builds PP-R2R; `make test` runs the tests.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
DATA   ?= ../shared/data
OUT    ?= out
SPLITS := train val_seen val_unseen test

.PHONY: data install test test-fast bench demo-data clean mattersim

# The main job: the paper's setting (--radius none) and the default (--radius mean) from
# $(DATA) when it holds the connectivity graphs and R2R splits, else the bundled demo sample.
data: install
	@if [ -d "$(DATA)/connectivity" ] && [ -d "$(DATA)/R2R" ]; then \
	  for r in none mean; do \
	    $(BIN)/pp-r2r build --connectivity "$(DATA)/connectivity" \
	      $(foreach s,$(SPLITS),"$(DATA)/R2R/R2R_$(s).json") \
	      --radius $$r --name pp_r2r_radius-$$r --out "$(OUT)" --force || exit 1; \
	  done; \
	else \
	  echo "No data at $(DATA) (set DATA=...): building the bundled demo sample." >&2; \
	  $(BIN)/pp-r2r build --out "$(OUT)" --force; \
	fi

# torch==2.13.0 first: that exact pin takes a CPU wheel from a local wheel cache where there
# is one; another spelling may download a multi-GB CUDA build.
install: $(VENV)/.installed
$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev,train]'
	touch $@

# Every test but the repeated oracles and the agent codebases' runs (pyproject's addopts: -m
# "not oracle and not agents"), in TEST_JOBS processes (pytest-xdist; a test file stays in one,
# so that a module's real-data builds are made once); pytest's exit status 5, no test
# collected, fails it too.
TEST_JOBS ?= 2
test: install
	$(BIN)/python -m pytest -n $(TEST_JOBS) --dist loadfile

# The quick subset: no test that reads ../shared/data, none marked slow (the README
# says how long each takes).
test-fast: install
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) \
	  -m "not realdata and not slow and not oracle and not agents"

# The second oracles of properties that make test checks once (marker oracle): the networkx and
# copy-per-cut baselines on every real split, and the like.
.PHONY: test-oracle
test-oracle: install
	$(BIN)/python -m pytest -m oracle

# The Matterport3D simulator's Python module (import MatterSim), built with rendering off from
# its source into $(VENV), for the tests that run the agent codebases (tests/test_agents.py).
# MATTERSIM_SRC: a checkout of github.com/peteanderson80/Matterport3DSimulator, anywhere.
# Needs the Debian/Ubuntu packages that tools/mattersim.sh names; about 15 s.
MATTERSIM_SRC ?=
mattersim: install
	VENV=$(VENV) tools/mattersim.sh "$(MATTERSIM_SRC)"

# The agent codebases' own code with the real simulator (marker agents: tests/test_agents.py,
# and the PROPER patches' runs); make test leaves them out. Needs make mattersim first.
.PHONY: test-agents
# Recurrent-VLN-BERT's transformers.pytorch_transformers: pyproject's agents extra (the
# package's own S3 and tokenizer dependencies are not used, so not installed).
test-agents: install
	$(BIN)/pip install --quiet --no-deps pytorch-transformers==1.1.0
	$(BIN)/pip install --quiet six regex requests
	$(BIN)/python -m pytest -q -m agents

# Speed and memory of the build against the networkx baselines and the true floor, the
# synthetic 10k/100k/1M series of distinct paths, and a profile (see benchmarks/run.py); prints
# the tables and records them in BENCHMARKS.md. About 10 minutes on an idle two-core machine.
# BENCH_ARGS="--scale 10000,100000 --rounds 3" for a quick run.
bench: install
	$(BIN)/python benchmarks/run.py --data "$(DATA)" --write $(BENCH_ARGS)

# Record again the golden outputs (tests/data/golden.json: the SHA-256 of the split files and
# deletable-edge tables of tests/golden.py's builds of $(DATA)) after a change that alters them
# on purpose; tests/test_golden.py compares them.
.PHONY: golden
golden: install
	$(BIN)/python tests/golden.py --record --data "$(DATA)"

# Rewrite pp_r2r/demo_data from its generator (a test checks it is up to date).
demo-data: install
	$(BIN)/python -m pp_r2r.io.demo

# Regenerate the README's two example figures (docs/img/) from the bundled demo sample, built
# with --radius none into $(OUT)/figures: one episode on a two-floor scan, and every
# perturbation of one path.
.PHONY: figures
figures: install
	$(BIN)/pp-r2r build --out "$(OUT)/figures" --radius none --force --quiet
	$(BIN)/pp-r2r render "$(OUT)/figures/pp_r2r_demo/1.0.0" --id 1000000008000 \
	  --size 760x600 -o docs/img/render_episode.png --quiet --force
	$(BIN)/pp-r2r render "$(OUT)/figures/pp_r2r_demo/1.0.0" --id 3 \
	  --size 1500x470 -o docs/img/render_path.png --quiet --force

clean:
	rm -rf $(OUT) build dist .pytest_cache .hypothesis
