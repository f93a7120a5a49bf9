# TransFrag: two commands on a fresh machine, `make dataset` and `make test`.
PY      ?= python3.11
VENV    ?= .venv
BIN     := $(VENV)/bin
PYTHON  := $(BIN)/python
# Extras installed by `make setup` (see pyproject.toml); all of them by default.
EXTRAS  ?= datagen,train,hardware,dev
ARGS    ?=
PYTEST_ARGS ?=
comma   := ,
STAMP   := $(VENV)/.installed-$(subst $(comma),-,$(EXTRAS))

.PHONY: setup dataset dataset-shards verify preview tactile-dataset train train-tactile train-material sweep evaluate export models rig-sim rig-selftest demo test test-fast lint format \
        bench bench-seg bench-material bench-retrieval clean-venv

$(STAMP): pyproject.toml
	@test -x $(PYTHON) || $(PY) -m venv $(VENV)
	$(PYTHON) -m pip install --quiet --upgrade "pip>=24" wheel
	$(PYTHON) -m pip install --quiet -e ".[$(EXTRAS)]"
	@touch $@

## setup: create .venv (Python 3.11) and install the project with its extras
setup: $(STAMP)

## dataset: render the embedded default dataset (override anything: make dataset ARGS="num_images=100 seed=3")
dataset: setup
	$(PYTHON) -m datagen.generate $(ARGS)

## dataset-shards: the same job split into SHARDS local parallel jobs (Hydra joblib launcher), then merged
SHARDS ?= 2
OUT    ?= data/transfrag_sharded
dataset-shards: setup
	$(PYTHON) -m datagen.generate --multirun hydra/launcher=joblib hydra.launcher.n_jobs=$(SHARDS) \
	  output_dir=$(OUT) shard.count=$(SHARDS) shard.index=$$(seq -s, 0 $$(($(SHARDS)-1))) \
	  render.threads=1 $(ARGS)
	@# one shard writes the dataset itself (no shards/ folder): nothing to merge
	@if [ $(SHARDS) -gt 1 ]; then $(BIN)/datagen merge $(OUT); fi

## verify / preview: check a dataset (DIR=...) or write its contact sheet
DIR ?= data/transfrag_default
verify: setup
	$(BIN)/datagen verify $(DIR)
preview: setup
	$(BIN)/datagen preview $(DIR)

## tactile-dataset: simulated GelSight Mini frames for the fragments of DIR (ARGS="seed=1 contacts_per_edge=4")
tactile-dataset: setup
	$(PYTHON) -m datagen.tactile_dataset dataset_dir=$(DIR) $(ARGS)

## train: train TransFragNet (make train ARGS="data.root=data/transfrag_default experiment=paper")
train: setup
	$(PYTHON) -m training.train $(ARGS)

## train-tactile: the contact U-Net on a tactile dataset (ARGS="data.root=data/transfrag_default/tactile")
train-tactile: setup
	$(PYTHON) -m training.train_tactile $(ARGS)

## train-material: the visual-tactile material classifier (ARGS="data.root=... model.variant=fused")
train-material: setup
	$(PYTHON) -m training.train_material $(ARGS)

## sweep: Hydra multirun hyper-parameter search with the Optuna sweeper
sweep: setup
	$(PYTHON) -m training.train -m hparams_search=transfragnet_optuna $(ARGS)

## evaluate: table-I style report over named test sets
evaluate: setup
	$(PYTHON) -m training.evaluate $(ARGS)

## export: ONNX + safetensors + metadata for the rig (make export CKPT=path/to/best.ckpt)
CKPT ?=
export: setup
	$(PYTHON) -m training.export checkpoint=$(CKPT) $(ARGS)

## models: render (or reuse ARGS="--dataset DIR"), train, evaluate and export the three networks into models/ with
## cards and manifest.yaml (make models ARGS="--preset quick"; presets in conf/models/, quick by default)
models: setup
	$(PYTHON) -m training.models_chain $(ARGS)

## rig-sim: the figure-12 loop on the simulated rig (DIR = a dataset, MODEL = an exported segmenter .onnx)
MODEL ?=
rig-sim: setup
	$(PYTHON) -m hardware.cli run rig.sim.dataset=$(DIR) models.segmenter=$(MODEL) $(ARGS)

## demo: the whole loop on the simulated rig (models by path; without MODEL the learned models of models/ when
## make models made them, else a labelled oracle detector; ARGS=--oracle forces the oracle)
MATERIAL_MODEL ?=
CONTACT_MODEL  ?=
demo: setup
	$(PYTHON) -m hardware.demo $(if $(MODEL),--model $(MODEL)) $(if $(MATERIAL_MODEL),--material-model $(MATERIAL_MODEL)) \
	  $(if $(CONTACT_MODEL),--contact-model $(CONTACT_MODEL)) $(ARGS)

## rig-selftest: hand-eye calibration round trip on synthetic board views
rig-selftest: setup
	$(PYTHON) -m hardware.cli selftest-handeye

## test: the whole suite, as CI runs it (fast, slow, blender and train tests)
test: setup
	$(PYTHON) -m pytest $(PYTEST_ARGS)

## test-fast: only the quick tests (no rendering, no training)
test-fast: setup
	$(PYTHON) -m pytest -m "not slow and not blender and not train" $(PYTEST_ARGS)

## lint: ruff
lint: setup
	$(BIN)/ruff check .

format: setup
	$(BIN)/ruff check --fix .

## bench: the data-generator benchmarks (JSON under benchmarks/results/)
bench: setup
	$(PYTHON) benchmarks/bench_datagen.py $(ARGS)

bench-seg: setup
	$(PYTHON) benchmarks/bench_segmentation.py $(ARGS)

bench-material: setup
	$(PYTHON) benchmarks/bench_material.py $(ARGS)

bench-retrieval: setup
	$(PYTHON) benchmarks/bench_retrieval_scaling.py $(ARGS)

clean-venv:
	rm -rf $(VENV)
