# lungmps: the two commands a new user needs are `make demo` and `make test`.
BUILD   ?= build
JOBS    ?= $(shell nproc 2>/dev/null || echo 2)
BIN     := $(BUILD)/bin
OUT     ?= out/demo
THREADS ?= $(JOBS)
# Extra CMake settings for a fresh build folder (CI: -DLUNGMPS_DEVELOPER=ON, warnings as errors).
CMAKE_ARGS ?=

.PHONY: format all deps configure build stages demo cohort install test test-fast test-unit test-validation test-pipeline test-sanitize fuzz bench stability study study-fe study-fe-lung study-sample study-dirlab sample_ct clean help run results docs

all: build

help:
	@echo "make demo    set up, build, run the whole pipeline on sample_ct/ (results in $(OUT))"
	@echo "make test    set up, build, run every test (ctest labels: unit, validation, pipeline)"
	@echo "make test-fast   the unit tests only (the edit-compile-test loop)"
	@echo "make format  lay the C++ sources out as .clang-format says (checked by the unit tests)"
	@echo "make bench   set up, build, print solver and neighbour-search figures"
	@echo "make results   every shared case, the phantom and verification cases and the bench: docs/results.md (about 10 min)"
	@echo "make docs    write each stage's --help into its guide, docs/stages/<stage>.md"
	@echo "make fuzz    build and run the libFuzzer targets (FUZZ_SECONDS=60 each)"
	@echo "make study   error against run time of the verification cases (out/study/)"
	@echo "make study-fe   the static cross-checks against CalculiX (block, sphere, cantilever; out/study/fe_*)"
	@echo "make study-fe-lung   the lung-shape traction case against CalculiX (Learn2Reg's mask, ../shared/data; out/study/fe_lung)"
	@echo "make study-dirlab   the same for DIR-Lab case 1 from its two CTs at 10/7/5/3.5 mm (../shared/data)"
	@echo "make run CT=... [END_CT=...] OUT=...   the pipeline on your own data (see README)"
	@echo "make cohort COHORT=table.csv [COHORT_OUT=out/cohort]   every patient of a cohort table on Snakemake (workflow/Snakefile)"
	@echo "make install PREFIX=...   the stages, scenes, and the particles and solver libraries (find_package(lungmps))"

deps:
	@scripts/install-deps.sh

# Ninja (a no-op build in 0.05 s where make's recursion takes a second: make demo checks the stages
# every time); a build folder made earlier keeps its generator.
$(BUILD)/CMakeCache.txt:
	cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release $(CMAKE_ARGS)

configure: deps $(BUILD)/CMakeCache.txt

build: configure
	cmake --build $(BUILD) -j$(JOBS)

test: build
	cd $(BUILD) && ctest --output-on-failure -j$(JOBS)

test-unit test-validation test-pipeline: build
	cd $(BUILD) && ctest --output-on-failure -j$(JOBS) -L $(subst test-,,$@)

# The C++ sources laid out as .clang-format says (the unit test Style.ClangFormat checks it).
format:
	@scripts/check-format.sh --fix

# The edit-compile-test loop: the unit tier (under a minute here).
test-fast: test-unit

# The workflow needs the four stage binaries only (not the tests): a fresh clone's demo builds those
# (CMake target `stages`: lungmps-segment, -voxelize, -simulate, -compare).
stages: configure
	cmake --build $(BUILD) -j$(JOBS) --target stages

# The stages that do not wait for each other (the two segmentations, voxelize beside the second)
# run side by side: -j$(JOBS).
demo: stages
	@$(MAKE) --no-print-directory -j$(JOBS) -f pipeline/workflow.mk demo BIN=$(abspath $(BIN)) OUT=$(OUT) THREADS=$(THREADS)

# make run CT=... [END_CT=...] OUT=... (or LABELS=/END_LABELS=), see pipeline/workflow.mk
run: stages
	@$(MAKE) --no-print-directory -f pipeline/workflow.mk run BIN=$(abspath $(BIN)) THREADS=$(THREADS)

# make cohort COHORT=table.csv: every patient of the table through the stages on Snakemake, on this
# machine's cores (JOBS), one thread per job; results in COHORT_OUT/<patient>/ and COHORT_OUT/cohort/.
# PROFILE=workflow/profiles/slurm: one cluster job per stage and patient instead (its threads and
# memory per job); SNAKEMAKE_ARGS= passes more (e.g. --dry-run).
COHORT_OUT ?= out/cohort
PROFILE ?=
SNAKEMAKE_ARGS ?=
cohort: configure
	@test -n "$(COHORT)" || { echo "make cohort: give COHORT=table.csv (see README, Cohorts)" >&2; exit 1; }
	@test -f "$(COHORT)" || { echo "make cohort: $(COHORT): no such file" >&2; exit 1; }
	cmake --build $(BUILD) -j$(JOBS) --target stages lungmps-study
	@mkdir -p $(COHORT_OUT)
	snakemake -s workflow/Snakefile -d $(COHORT_OUT) $(if $(PROFILE),--profile $(abspath $(PROFILE)),--cores $(JOBS)) --rerun-incomplete \
	  --config cohort=$(abspath $(COHORT)) bin=$(abspath $(BIN)) $(SNAKEMAKE_ARGS)

bench: build
	$(BIN)/lungmps-bench $(BUILD)/bench.csv

# The figures that hold today: docs/results.md and the README's table of worked examples
# (scripts/results.py; the shared data at ../shared/data or LUNGMPS_SHARED_DATA).
results: build
	python3 scripts/results.py --bin $(abspath $(BIN))

# Each stage's guide shows its current --help (the unit test Docs.EveryStageGuideShowsItsCurrentOptions checks it).
docs: build
	scripts/stage-docs.sh $(BIN)

# AddressSanitizer + UndefinedBehaviorSanitizer build of the unit tests, the fuzz entries' seeds,
# mutations and regressions, and the fast solver validation cases (build-sanitize/). Known leaks
# inside VTK and ITK readers are suppressed by name (tests/fuzz/lsan.supp).
SAN_TESTS := unit_core_tests unit_particles_tests unit_scene_tests unit_fuzz_tests validation_solver_tests
test-sanitize: configure
	cmake -S . -B build-sanitize $(if $(wildcard build-sanitize/CMakeCache.txt),,-G Ninja) -DCMAKE_BUILD_TYPE=RelWithDebInfo \
	  -DCMAKE_CXX_FLAGS="-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined" \
	  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined"
	cmake --build build-sanitize -j$(JOBS) --target $(SAN_TESTS)
	cd build-sanitize && ASAN_OPTIONS=detect_leaks=1:fast_unwind_on_malloc=0 UBSAN_OPTIONS=print_stacktrace=1 \
	  LSAN_OPTIONS=suppressions=$(abspath tests/fuzz/lsan.supp):print_suppressions=0 \
	  ctest --output-on-failure -j$(JOBS) -R '^(Config|Sha256|AtomicFile|Csv|Grid|Units|LandmarkAnalysis|Neighbours|Voxelize|VtuIo|DisplacementField|Scene|Model|Simulation|PairLoop|PairKernels|Viscosity|FuzzEntries)\.|SolverValidation\.(RigidRotation|LameSphere|EnergyConserved|HandDt|TargetSurface|PrescribedAffine|StiffAndExtreme)'

# libFuzzer targets for every reader of a user's file (clang, ASan+UBSan, build-fuzz/);
# FUZZ_SECONDS per target (default 60), e.g. make fuzz FUZZ_SECONDS=600.
fuzz: build
	@scripts/install-deps.sh --fuzz
	@LUNGMPS_ITK_LIB=$(abspath $(BUILD))/segmentation/liblungmps_itk.a scripts/fuzz.sh

# Error against run time of the verification cases (docs/study.md): out/study/<case>/study.{csv,svg,png}.
study: build
	$(BIN)/lungmps-study --case creep_b --out out/study/creep_b
	$(BIN)/lungmps-study --case bar --out out/study/bar
	$(BIN)/lungmps-study --case cantilever --formulations mps_song --out out/study/cantilever

# The static cross-checks against CalculiX (references in tests/validation/reference/).
FE_REF = tests/validation/reference
study-fe: build
	$(BIN)/lungmps-study --case fe_block --reference $(FE_REF)/static_block_calculix.txt --formulations mps_song,tl_corrected,tl_cell --out out/study/fe_block
	$(BIN)/lungmps-study --case fe_sphere --reference $(FE_REF)/static_sphere_calculix.txt --formulations mps_song,tl_corrected,tl_cell --out out/study/fe_sphere
	$(BIN)/lungmps-study --case fe_cantilever --reference $(FE_REF)/static_cantilever_calculix.txt --resolutions 5 --formulations mps_song,tl_corrected --out out/study/fe_cantilever

# The lung-shape traction case (the Learn2Reg expiration mask split into its lungs, 5 mm,
# ../shared/data) against CalculiX on the same cells (docs/calculix/lung_traction.py made the references):
# held particles against the FE's inner clamp, the mirror clamp against its clamp of the held cells.
L2R ?= ../shared/data/learn2reg-lungct-012
study-fe-lung: build
	@test -f $(L2R)/case_012_exp.nii.gz || { echo "make study-fe-lung: $(L2R) is absent (set L2R=)" >&2; exit 1; }
	$(BIN)/lungmps-segment --labels $(L2R)/case_012_exp.nii.gz --out out/study/fe_lung/segment
	$(BIN)/lungmps-voxelize --labels out/study/fe_lung/segment/labels.nii.gz --spacing-mm 5 --image-border closed --out out/study/fe_lung/voxelize
	$(BIN)/lungmps-study --case fe_lung --particles out/study/fe_lung/voxelize/particles.vtu --reference $(FE_REF)/lung_traction_5mm_inner_calculix.txt --formulations mps_song,tl_corrected,tl_cell --out out/study/fe_lung/fixed
	$(BIN)/lungmps-study --case fe_lung --particles out/study/fe_lung/voxelize/particles.vtu --reference $(FE_REF)/lung_traction_5mm_calculix.txt --formulations mps_song --mirror-clamp --out out/study/fe_lung/mirror

# The workflow on sample_ct/ (labels, surface-driven) at several spacings, then the runs' mean
# landmark error against wall time (out/study/sample_ct/).
STUDY_SPACINGS ?= 10 7 5 3.5
# The same on DIR-Lab case 1 from its two CTs (the registration drive, ../shared/data), plus the
# symplectic Euler integrator at 5 mm: out/study/dirlab1/summary. The segmentation and registration
# of the first run are reused by the others (copied with their stamps; the same inputs).
DIRLAB ?= ../shared/data/dirlab-4dct-case1
dirlab_run = $(MAKE) --no-print-directory -f pipeline/workflow.mk run BIN=$(abspath $(BIN)) THREADS=$(THREADS) \
  CT=$(DIRLAB)/case1_exhale_ct.nii.gz END_CT=$(DIRLAB)/case1_inhale_ct.nii.gz LANDMARKS=$(DIRLAB)/case1_landmarks_mm.csv
# (shell, with d set: the run folder gets s5's segmentation and registration and their stamps)
dirlab_reuse = mkdir -p $$d/.args; for st in segment segment_end register; do \
  test -d $$d/$$st || cp -a out/study/dirlab1/s5/$$st $$d/; \
  test -f $$d/.args/$$st || cp -a out/study/dirlab1/s5/.args/$$st $$d/.args/; done
study-dirlab: build
	@test -f $(DIRLAB)/case1_exhale_ct.nii.gz || { echo "make study-dirlab: $(DIRLAB) is absent (set DIRLAB=)" >&2; exit 1; }
	@mkdir -p out/study/dirlab1
	@$(dirlab_run) SPACING=5 OUT=out/study/dirlab1/s5 > /dev/null
	@for s in $(STUDY_SPACINGS); do d=out/study/dirlab1/s$$s; $(dirlab_reuse); \
	  $(dirlab_run) SPACING=$$s OUT=$$d > /dev/null || exit 1; done
	@sed 's/"semi_implicit", "safety": 0.8/"symplectic_euler", "safety": 0.8/' pipeline/scenes/registration_driven.json \
	  > out/study/dirlab1/registration_driven_symplectic.json
	@d=out/study/dirlab1/s5_symplectic; $(dirlab_reuse); \
	  $(dirlab_run) SPACING=5 SCENE=out/study/dirlab1/registration_driven_symplectic.json OUT=$$d > /dev/null
	$(BIN)/lungmps-study --case runs --runs $$(echo $(STUDY_SPACINGS) | sed 's|\([^ ]*\)|out/study/dirlab1/s\1|g; s| |,|g'),out/study/dirlab1/s5_symplectic \
	  --out out/study/dirlab1/summary --force

study-sample: build
	@for s in $(STUDY_SPACINGS); do \
	  $(MAKE) --no-print-directory -f pipeline/workflow.mk run BIN=$(abspath $(BIN)) THREADS=$(THREADS) SPACING=$$s \
	    LABELS=sample_ct/exhale_labels.nii.gz END_LABELS=sample_ct/inhale_labels.nii.gz LANDMARKS=sample_ct/landmarks.csv \
	    OUT=out/study/sample_ct/s$$s > /dev/null || exit 1; done
	$(BIN)/lungmps-study --case runs --runs $$(echo $(STUDY_SPACINGS) | sed 's|\([^ ]*\)|out/study/sample_ct/s\1|g; s| |,|g') \
	  --out out/study/sample_ct/summary --force

stability: build
	$(BIN)/lungmps-bench --stability docs/stability.md

# Regenerates the committed phantom in sample_ct/ (a test checks that it still matches).
sample_ct: build
	$(BIN)/lungmps-phantom --out $(BUILD)/sample_ct_new
	cp $(BUILD)/sample_ct_new/*.nii.gz $(BUILD)/sample_ct_new/landmarks.csv $(BUILD)/sample_ct_new/phantom.json sample_ct/

# make install PREFIX=/opt/lungmps: the stage binaries, scenes, and the particles and solver
# libraries with a CMake package config (find_package(lungmps)).
PREFIX ?= /usr/local
install: build
	cmake --install $(BUILD) --prefix $(PREFIX)

clean:
	rm -rf $(BUILD) build-sanitize build-fuzz out
