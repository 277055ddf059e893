# The lungmps workflow: one target per stage with real file dependencies. A stage re-runs only
# when its inputs, parameters or binary change; the file make tracks is each stage's summary
# <stage>.json, written last and removed when the stage starts, so a failed stage runs again.
#
#   make run CT=scan/ END_CT=insp.nii.gz OUT=out/patient1 [LANDMARKS=points.csv] [TUMOR_SEED=x,y,z]
#   make run CT=exhale.nii.gz END_CT=inhale.nii.gz LANDMARKS_DIRLAB=case_T50_xyz.txt,case_T00_xyz.txt OUT=...
#   make run LABELS=exp_labels.nii.gz END_LABELS=insp_labels.nii.gz LANDMARKS=case.csv LANDMARKS_VOXELS=1 OUT=...
#   make run CT4D=4dct.nii.gz (or a DICOM folder of one series per phase) [CT4D_FIRST=5] OUT=...   (a breathing cycle)
#   make demo                      (the same on sample_ct/, compared with the phantom's truth)
#
# CT / END_CT: start and end-inspiration CT (DICOM folder, NIfTI, MetaImage, NRRD), or LABELS /
# END_LABELS: label maps instead. DRIVE: registration (the default when both CTs are given: the
# lung surfaces follow lungmps-register's deformable registration of the two CTs, which carries
# the sliding the vessels show; REGISTER_PARAMS= its parameter file), aligned (the default with
# label maps: each lung's global map from lungmps-align, the physics the residual), surface (each
# lung pulled to its end surface), predict (lungmps-predict's population breathing model at one
# amplitude: AMPLITUDE_ML= the lungs' volume change in ml, DIAPHRAGM_MM= the dome's descent, or
# TRACE= a CSV of either against time for a cycle; without one, the volume change alone is measured
# from END_CT / END_LABELS, which otherwise only compare reads; PREDICT_PARAMS= the model's fractions
# and kinematics; the lungs' surfaces follow its motion, the rest by elasticity) or calibrated (the seed 001 scene). SCENE, SPACING, THREADS,
# SEGMENT_PARAMS override the defaults. OPEN=superior (or inferior, ...): the start scan cut the
# lungs on that side (a short field of view); those particles, within OPEN_DEPTH_MM (default one
# spacing) of that side's extreme, get no pull. Tissue that reaches the image edge is open too,
# unless BORDER=closed (lungmps-voxelize --image-border closed: the edge is the tissue's own surface).
# DROP_THIN: lungmps-voxelize --drop-thin (1, the default for the surface drive: tissue one lattice
# site thick is dropped, as the surface pull folds such sheets until a pair is crushed; 0, the
# default for the calibrated drive: every node kept).
# START_SURFACE: where the surface drive's targets start: labels (the default: the start label
# map's surfaces, so that each surface particle keeps its offset from the true surface) or cells
# (the particles' own lattice cells).
# With CT=, voxelize gets --ct CT: each particle carries its HU (point array hu), for a scene
# material's ct_stiffness_exponent and for colouring in ParaView.
# TUMOR_RTSTRUCT (and TUMOR_ROI): the tumor from a DICOM RTSTRUCT drawn on CT (lungmps-segment
# --tumor-rtstruct / --roi) instead of TUMOR_SEED's region growing.
# COMPARE_LABELS: the labels to judge against (default the end labels). Every result lands under OUT.
# make graph (same variables): the run's stages, one line each: name, summary file, prerequisites
# (workflow/Snakefile builds its rules from it, so that both engines run the same commands).
BIN     ?= build/bin
OUT     ?= out/run
THREADS ?= 2
SPACING ?= 5
SEGMENT_PARAMS ?=
TUMOR_SEED ?=
TUMOR_RTSTRUCT ?=
TUMOR_ROI ?=
LANDMARKS ?=
LANDMARKS_VOXELS ?=
LANDMARKS_DIRLAB ?=
OPEN ?=
# ALLOW_DRIFT=1: compare keeps the result of a run that drifted against its targets (else it exits 3).
ALLOW_DRIFT ?=
OPEN_DEPTH_MM ?=
BORDER ?=
START_SURFACE ?= labels

# A breathing cycle (4D-CT): PHASE_CTS=p0,p1,..,pN-1 (each phase's CT, in order) or PHASE_LABELS=
# (their label maps). Phase 0 is the start (segmented as CT=); the others are segmented under
# $(OUT)/phases/KK/; one surface-driven simulation (SCENE default breathing_cycle.json) goes through
# phases 1..N-1 and back to phase 0, and compare judges every phase (PHASE_LANDMARKS=l1,..,lN-1,l0:
# landmark pairs phase 0 -> phase k, in the simulation's order: phases 1..N-1, then 0).
comma := ,
space := $(empty) $(empty)
# CT4D=: a 4-D CT instead (a 4-D .nii.gz/.mha/.nrrd, or a DICOM folder of one series per phase,
# ordered by its phase tag; lungmps-phases --list shows the order), split into $(OUT)/phases_ct/ by
# lungmps-phases, then the same as PHASE_CTS. CT4D_FIRST=K: the cycle starts at the file's phase K
# (e.g. 5 for end-exhale T50 when the scanner's phase 0 is end-inhale T00).
CT4D ?=
CT4D_FIRST ?=
phases_args = --ct4d $(CT4D) $(if $(CT4D_FIRST),--first $(CT4D_FIRST))
ifneq ($(CT4D),)
ifneq ($(PHASE_CTS)$(PHASE_LABELS),)
$(error give CT4D= or PHASE_CTS= / PHASE_LABELS=, not both)
endif
ct4d_count := $(shell $(BIN)/lungmps-phases $(phases_args) --count 2>/dev/null)
ifeq ($(ct4d_count),)
$(error CT4D=$(CT4D): $(shell $(BIN)/lungmps-phases $(phases_args) --count 2>&1 >/dev/null))
endif
PHASE_CTS := $(subst $(space),$(comma),$(foreach k,$(shell seq -f %02g 0 $$(( $(ct4d_count) - 1 ))),$(OUT)/phases_ct/phase_$(k)_ct.nii))
endif
PHASE_CTS ?=
PHASE_LABELS ?=
PHASE_LANDMARKS ?=
phase_inputs := $(subst $(comma), ,$(or $(PHASE_CTS),$(PHASE_LABELS)))
ifneq ($(phase_inputs),)
ifneq ($(CT)$(END_CT)$(LABELS)$(END_LABELS),)
$(error give PHASE_CTS= or PHASE_LABELS= without CT=, END_CT=, LABELS= or END_LABELS=)
endif
ifeq ($(word 2,$(phase_inputs)),)
$(error PHASE_CTS / PHASE_LABELS: give two phases or more, comma-separated)
endif
phase_ids := $(shell seq -f %02g 1 $$(( $(words $(phase_inputs)) - 1 )))
ifneq ($(PHASE_CTS),)
CT := $(firstword $(phase_inputs))
phase_labels := $(foreach k,$(phase_ids),$(OUT)/phases/$(k)/labels.nii.gz)
else
LABELS := $(firstword $(phase_inputs))
phase_labels := $(wordlist 2,$(words $(phase_inputs)),$(phase_inputs))
endif
DRIVE := surface
SCENE ?= pipeline/scenes/breathing_cycle.json
endif

# The drive, from what was given (DRIVE= overrides): registration with two CTs, aligned with two
# label maps (or a CT and end labels), calibrated with one state only; a breathing cycle's is surface.
DRIVE ?=
EFFECTIVE_DRIVE := $(or $(DRIVE),$(if $(and $(CT),$(END_CT)),registration,$(if $(or $(END_CT),$(END_LABELS)),aligned,calibrated)))

# SPLIT_LUNGS=1 with LABELS= / END_LABELS=: label maps whose two lungs are one label (Learn2Reg's
# masks) go through lungmps-segment --labels first, which splits them into right (1) and left (2),
# at their contact where they touch (a mask of one lung is kept as it is). The aligned drive does
# so by default (each lung its own global map); SPLIT_LUNGS=0 keeps the labels as given.
SPLIT_LUNGS ?= $(if $(filter aligned predict,$(EFFECTIVE_DRIVE)),1)
split := $(if $(and $(filter-out 0,$(SPLIT_LUNGS)),$(if $(phase_inputs),,x)),x)
START_LABELS    := $(if $(CT),$(OUT)/segment/labels.nii.gz,$(if $(and $(split),$(LABELS)),$(OUT)/split/labels.nii.gz,$(LABELS)))
END_LABELS_FILE := $(if $(phase_inputs),$(START_LABELS),$(if $(END_CT),$(OUT)/segment_end/labels.nii.gz,$(if $(and $(split),$(END_LABELS)),$(OUT)/split_end/labels.nii.gz,$(END_LABELS))))
COMPARE_LABELS  ?= $(END_LABELS_FILE)
REGISTER_PARAMS ?=
ALIGN_PARAMS ?=
PREDICT_PARAMS ?=
AMPLITUDE_ML ?=
DIAPHRAGM_MM ?=
TRACE ?=
ifeq ($(EFFECTIVE_DRIVE),registration)
SCENE ?= pipeline/scenes/registration_driven.json
TARGET :=
DISPLACEMENT := $(OUT)/register/displacement.mha
DROP_THIN ?= 1
else ifeq ($(EFFECTIVE_DRIVE),surface)
SCENE ?= pipeline/scenes/surface_driven.json
TARGET := $(if $(phase_inputs),$(subst $(space),$(comma),$(strip $(phase_labels) $(START_LABELS))),$(END_LABELS_FILE))
DROP_THIN ?= 1
else ifeq ($(EFFECTIVE_DRIVE),aligned)
SCENE ?= pipeline/scenes/surface_aligned.json
TARGET := $(END_LABELS_FILE)
ALIGNMENT := $(OUT)/align/alignment.json
DROP_THIN ?= 1
else ifeq ($(EFFECTIVE_DRIVE),predict)
SCENE ?= pipeline/scenes/predict.json
TARGET :=
DISPLACEMENT := $(OUT)/predict/displacement.mha
DROP_THIN ?= 1
else
SCENE ?= pipeline/scenes/seed001_inspiration.json
TARGET :=
CALIBRATE := $(END_LABELS_FILE)
DROP_THIN ?= 0
endif

# The scene simulate runs: SCENE, or with DRIVE=predict TRACE=... SCENE put on the trace's profile.
SIM_SCENE := $(if $(and $(filter predict,$(EFFECTIVE_DRIVE)),$(TRACE)),$(OUT)/predict/scene.json,$(SCENE))

common   = --threads $(THREADS)
seg_opts = $(if $(SEGMENT_PARAMS),--params $(SEGMENT_PARAMS))
seg_args = $(seg_opts) $(if $(TUMOR_SEED),--tumor-seed $(TUMOR_SEED)) $(if $(TUMOR_RTSTRUCT),--tumor-rtstruct $(TUMOR_RTSTRUCT)) $(if $(TUMOR_ROI),--roi $(TUMOR_ROI))
vox_args = $(if $(CT),--ct $(CT)) --spacing-mm $(SPACING) --drop-thin $(DROP_THIN) $(if $(BORDER),--image-border $(BORDER)) $(if $(OPEN),--open $(OPEN))$(if $(OPEN_DEPTH_MM), --open-depth-mm $(OPEN_DEPTH_MM))
cmp_args = $(if $(ALLOW_DRIFT),--allow-drift) $(if $(PHASE_LANDMARKS),--phase-landmarks $(PHASE_LANDMARKS)) $(if $(LANDMARKS_VOXELS),--landmarks-voxels) $(if $(LANDMARKS_DIRLAB),--landmarks-dirlab $(LANDMARKS_DIRLAB)) $(if $(CT),--start-ct $(CT))$(if $(and $(CT),$(END_CT)), --end-ct $(END_CT))
reg_landmarks = $(if $(LANDMARKS),$(if $(LANDMARKS_VOXELS),,--landmarks $(LANDMARKS)))
start_arg = $(if $(filter labels,$(START_SURFACE)),--start-labels $(START_LABELS))

# A stage's options and input paths from the command line (SPACING=, OPEN=, SCENE=, ...) are
# prerequisites too: each stage has a stamp under $(OUT)/.args that is rewritten only when they
# change, so that a new SPACING re-runs voxelize and what follows, and the same command twice runs
# nothing.
define stamp
@mkdir -p $(@D); printf '%s\n' '$(1)' | cmp -s - $@ || printf '%s\n' '$(1)' > $@
endef

.PHONY: run demo check-inputs graph FORCE
.DELETE_ON_ERROR:

# Each stage's options (the stamp's content), named once: the stamps and `make graph` use them.
args_segment     = $(CT) $(seg_args)
args_segment_end = $(END_CT) $(seg_opts)
args_split       = $(LABELS)
args_split_end   = $(END_LABELS)
args_voxelize    = $(START_LABELS) $(vox_args)
args_register    = $(CT) $(END_CT) $(REGISTER_PARAMS) $(reg_landmarks)
args_align       = $(START_LABELS) $(END_LABELS_FILE) $(ALIGN_PARAMS) $(LANDMARKS) $(LANDMARKS_VOXELS)
predict_amp      = $(if $(TRACE),--trace $(TRACE) --scene $(SCENE),$(if $(AMPLITUDE_ML),--volume-change-ml $(AMPLITUDE_ML),$(if $(DIAPHRAGM_MM),--diaphragm-mm $(DIAPHRAGM_MM),--end-labels $(END_LABELS_FILE))))
args_predict     = $(START_LABELS) $(predict_amp) $(PREDICT_PARAMS) $(CT)
args_simulate    = $(EFFECTIVE_DRIVE) $(SIM_SCENE) $(TARGET) $(if $(TARGET),$(start_arg)) $(CALIBRATE) $(DISPLACEMENT) $(ALIGNMENT)
args_compare     = $(COMPARE_LABELS) $(LANDMARKS) $(cmp_args)

FORCE:
$(OUT)/.args/%: FORCE
	$(call stamp,$(args_$*))

demo:
	@$(MAKE) --no-print-directory -f pipeline/workflow.mk run BIN=$(BIN) OUT=$(OUT) THREADS=$(THREADS) \
	  CT=sample_ct/exhale_ct.nii.gz END_CT=sample_ct/inhale_ct.nii.gz \
	  COMPARE_LABELS=sample_ct/inhale_labels.nii.gz LANDMARKS=sample_ct/landmarks.csv DRIVE=$(or $(DRIVE),aligned)

run: check-inputs $(OUT)/compare/compare.json
	@echo ""
	@echo "lungmps results in $(OUT) (drive: $(EFFECTIVE_DRIVE), scene $(SIM_SCENE)):"
	@echo "  report: $(OUT)/compare/report.json$(if $(LANDMARKS),; landmark errors $(OUT)/compare/landmark_errors.csv)"
	@echo "  plots: $(OUT)/compare/*.png (and .svg)"
	@echo "  ParaView: $(OUT)/simulate/series.pvd (time series, positions already moved: no Warp By Vector), $(OUT)/simulate/final.vtu, $(OUT)/compare/surface_*.vtp, $(OUT)/compare/deformed_start_labels.mha$(if $(CT), $(OUT)/segment/labels.mha)"
	@echo "  tumor trajectory: $(OUT)/simulate/tumor_trajectory.csv; fields: $(OUT)/compare/displacement_forward_mm.mha (start grid), $(OUT)/compare/displacement_pullback_mm.mha (end grid, for plastimatch warp --xf)"
	@echo "  labels: $(START_LABELS)$(if $(END_LABELS_FILE), and $(END_LABELS_FILE)); particles $(OUT)/voxelize/particles.vtu"
	@$(if $(DISPLACEMENT),echo "  $(if $(filter predict,$(EFFECTIVE_DRIVE)),predicted motion,registration): $(DISPLACEMENT) (vector image, mm, LPS; x + u(x) is where start point x goes)")
	@$(if $(CT),echo "  deformed start CT: $(OUT)/compare/deformed_start_ct.nii.gz (end grid)$(if $(wildcard $(OUT)/compare/rtstruct_start.dcm),; DICOM RT: $(OUT)/compare/rtstruct_start.dcm and rtstruct_simulated.dcm (they reference $(CT)))")

check-inputs:
	@test -n "$(START_LABELS)" || { echo "make run: give CT=... (or LABELS=...)" >&2; exit 1; }
	@case "$(START_SURFACE)" in labels|cells) ;; *) echo "make run: START_SURFACE=$(START_SURFACE): give labels or cells" >&2; exit 1;; esac
	@case "$(EFFECTIVE_DRIVE)" in registration|surface|aligned|predict|calibrated) ;; *) echo "make run: DRIVE=$(EFFECTIVE_DRIVE): give registration, surface, aligned, predict or calibrated" >&2; exit 1;; esac
	@test "$(EFFECTIVE_DRIVE)" != predict -o -n "$(AMPLITUDE_ML)$(DIAPHRAGM_MM)$(TRACE)$(END_LABELS_FILE)" || { echo "make run: DRIVE=predict needs AMPLITUDE_ML=..., DIAPHRAGM_MM=..., TRACE=... or END_CT= / END_LABELS= to measure the volume change from" >&2; exit 1; }
	@test "$(words $(AMPLITUDE_ML) $(DIAPHRAGM_MM) $(TRACE))" -le 1 || { echo "make run: AMPLITUDE_ML, DIAPHRAGM_MM and TRACE exclude each other" >&2; exit 1; }
	@test "$(EFFECTIVE_DRIVE)" != surface -o -n "$(END_LABELS_FILE)" || { echo "make run: DRIVE=surface needs END_CT=... or END_LABELS=..." >&2; exit 1; }
	@test "$(EFFECTIVE_DRIVE)" != aligned -o -n "$(END_LABELS_FILE)" || { echo "make run: DRIVE=aligned needs END_CT=... or END_LABELS=..." >&2; exit 1; }
	@test "$(EFFECTIVE_DRIVE)" != registration -o -n "$(CT)" -a -n "$(END_CT)" || { echo "make run: DRIVE=registration needs CT=... and END_CT=..." >&2; exit 1; }

# Each stage's prerequisites, named once: the rules below and `make graph` (the stages, their
# summaries and prerequisites, which workflow/Snakefile reads) use the same lists.
segment_deps     = $(CT) $(BIN)/lungmps-segment $(SEGMENT_PARAMS) $(TUMOR_RTSTRUCT)
segment_end_deps = $(END_CT) $(BIN)/lungmps-segment $(SEGMENT_PARAMS)
split_deps       = $(LABELS) $(BIN)/lungmps-segment
split_end_deps   = $(END_LABELS) $(BIN)/lungmps-segment
register_deps    = $(CT) $(END_CT) $(LANDMARKS) $(OUT)/segment/segment.json $(OUT)/segment_end/segment.json $(BIN)/lungmps-register $(REGISTER_PARAMS)
voxelize_deps    = $(START_LABELS) $(CT) $(BIN)/lungmps-voxelize
align_deps       = $(START_LABELS) $(END_LABELS_FILE) $(LANDMARKS) $(BIN)/lungmps-align $(ALIGN_PARAMS)
predict_deps     = $(START_LABELS) $(CT) $(if $(AMPLITUDE_ML)$(DIAPHRAGM_MM)$(TRACE),,$(END_LABELS_FILE)) $(TRACE) $(if $(TRACE),$(SCENE)) $(BIN)/lungmps-predict $(PREDICT_PARAMS)
simulate_deps    = $(OUT)/voxelize/voxelize.json $(SIM_SCENE) $(subst $(comma), ,$(TARGET)) $(CALIBRATE) $(DISPLACEMENT) $(ALIGNMENT) $(BIN)/lungmps-simulate
compare_deps     = $(OUT)/simulate/simulate.json $(COMPARE_LABELS) $(LANDMARKS) $(subst $(comma), ,$(LANDMARKS_DIRLAB) $(PHASE_LANDMARKS)) $(BIN)/lungmps-compare
phases_deps      = $(CT4D) $(BIN)/lungmps-phases
args_phases      = $(phases_args)
summary_phases = $(OUT)/phases_ct/phases.json
summary_segment = $(OUT)/segment/segment.json
summary_segment_end = $(OUT)/segment_end/segment.json
summary_split = $(OUT)/split/segment.json
summary_split_end = $(OUT)/split_end/segment.json
summary_register = $(OUT)/register/register.json
summary_align = $(OUT)/align/align.json
summary_predict = $(OUT)/predict/predict.json
summary_voxelize = $(OUT)/voxelize/voxelize.json
summary_simulate = $(OUT)/simulate/simulate.json
summary_compare = $(OUT)/compare/compare.json
# The stages this run has, in order.
run_stages = $(if $(CT4D),phases) $(if $(CT),segment) $(if $(and $(split),$(LABELS)),split) $(if $(and $(split),$(END_LABELS)),split_end) $(if $(PHASE_CTS),$(addprefix phase_,$(phase_ids))) $(if $(END_CT),segment_end) $(if $(filter registration,$(EFFECTIVE_DRIVE)),register) $(if $(filter aligned,$(EFFECTIVE_DRIVE)),align) $(if $(filter predict,$(EFFECTIVE_DRIVE)),predict) voxelize simulate compare

# make graph ...: one line per stage of this run, tab-separated: its name, its summary file, its
# prerequisites (space-separated), its options (the stamp).
graph: check-inputs
	@$(foreach st,$(run_stages),printf '%s\t%s\t%s\t%s\n' '$(st)' '$(summary_$(st))' '$(strip $($(st)_deps))' '$(strip $(args_$(st)))';)

$(OUT)/phases_ct/phases.json: $(phases_deps) $(OUT)/.args/phases
	$(BIN)/lungmps-phases $(phases_args) --out $(@D) $(common)
$(OUT)/phases_ct/phase_%_ct.nii: $(OUT)/phases_ct/phases.json ;

$(OUT)/segment/segment.json: $(segment_deps) $(OUT)/.args/segment
	$(BIN)/lungmps-segment --ct $(CT) --out $(@D) $(common) $(seg_args)
$(OUT)/segment/labels.nii.gz: $(OUT)/segment/segment.json ;

$(OUT)/segment_end/segment.json: $(segment_end_deps) $(OUT)/.args/segment_end
	$(BIN)/lungmps-segment --ct $(END_CT) --out $(@D) $(common) $(seg_opts)
$(OUT)/segment_end/labels.nii.gz: $(OUT)/segment_end/segment.json ;

$(OUT)/split/segment.json: $(split_deps) $(OUT)/.args/split
	$(BIN)/lungmps-segment --labels $(LABELS) --out $(@D) $(common)
$(OUT)/split/labels.nii.gz: $(OUT)/split/segment.json ;
$(OUT)/split_end/segment.json: $(split_end_deps) $(OUT)/.args/split_end
	$(BIN)/lungmps-segment --labels $(END_LABELS) --out $(@D) $(common)
$(OUT)/split_end/labels.nii.gz: $(OUT)/split_end/segment.json ;

# The phases after the first (PHASE_CTS): one segment stage each, phases/KK/.
define phase_segment_rule
summary_phase_$(1) := $(OUT)/phases/$(1)/segment.json
phase_$(1)_deps := $(2) $(BIN)/lungmps-segment $(SEGMENT_PARAMS)
args_phase_$(1) := $(2) $(seg_opts)
$(OUT)/phases/$(1)/segment.json: $(2) $(BIN)/lungmps-segment $(SEGMENT_PARAMS) $(OUT)/.args/segment_end
	$(BIN)/lungmps-segment --ct $(2) --out $$(@D) $(common) $(seg_opts)
$(OUT)/phases/$(1)/labels.nii.gz: $(OUT)/phases/$(1)/segment.json ;
endef
$(if $(PHASE_CTS),$(foreach k,$(phase_ids),$(eval $(call phase_segment_rule,$(k),$(word $(shell expr $(k:0%=%) + 1),$(phase_inputs))))))

$(OUT)/register/register.json: $(register_deps) $(OUT)/.args/register
	$(BIN)/lungmps-register --start-ct $(CT) --end-ct $(END_CT) --start-labels $(OUT)/segment/labels.nii.gz \
	  --end-labels $(OUT)/segment_end/labels.nii.gz $(if $(REGISTER_PARAMS),--params $(REGISTER_PARAMS)) $(reg_landmarks) --out $(@D) $(common)
$(OUT)/register/displacement.mha: $(OUT)/register/register.json ;

$(OUT)/align/align.json: $(align_deps) $(OUT)/.args/align
	$(BIN)/lungmps-align --start-labels $(START_LABELS) --end-labels $(END_LABELS_FILE) $(if $(ALIGN_PARAMS),--params $(ALIGN_PARAMS)) \
	  $(if $(LANDMARKS),$(if $(LANDMARKS_DIRLAB),,--landmarks $(LANDMARKS) $(if $(LANDMARKS_VOXELS),--landmarks-voxels))) --out $(@D) $(common)
$(OUT)/align/alignment.json: $(OUT)/align/align.json ;

$(OUT)/predict/predict.json: $(predict_deps) $(OUT)/.args/predict
	$(BIN)/lungmps-predict --labels $(START_LABELS) $(if $(CT),--ct $(CT)) $(predict_amp) $(if $(PREDICT_PARAMS),--params $(PREDICT_PARAMS)) --out $(@D) $(common)
$(OUT)/predict/displacement.mha $(OUT)/predict/alignment.json $(OUT)/predict/labels.nii.gz $(OUT)/predict/scene.json: $(OUT)/predict/predict.json ;

$(OUT)/voxelize/voxelize.json: $(voxelize_deps) $(OUT)/.args/voxelize
	$(BIN)/lungmps-voxelize --labels $(START_LABELS) $(vox_args) --out $(@D) $(common)

$(OUT)/simulate/simulate.json: $(simulate_deps) $(OUT)/.args/simulate
	$(BIN)/lungmps-simulate --particles $(OUT)/voxelize/particles.vtu --scene $(SIM_SCENE) \
	  $(if $(TARGET),--target-labels $(TARGET) $(start_arg)) $(if $(CALIBRATE),--calibrate-to $(CALIBRATE)) \
	  $(if $(DISPLACEMENT),--target-displacement $(DISPLACEMENT)) $(if $(ALIGNMENT),--alignment $(ALIGNMENT)) --out $(@D) $(common)

$(OUT)/compare/compare.json: $(compare_deps) $(OUT)/.args/compare
	$(BIN)/lungmps-compare --initial $(OUT)/voxelize/particles.vtu --sim $(OUT)/simulate --start-labels $(START_LABELS) \
	  $(if $(COMPARE_LABELS),--end-labels $(COMPARE_LABELS)) $(if $(LANDMARKS),--landmarks $(LANDMARKS)) \
	  $(cmp_args) --out $(@D) $(common)
