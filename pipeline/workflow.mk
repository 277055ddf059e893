# The lungmps workflow: one target per stage, real file dependencies. A stage re-runs only when
# its inputs or parameters change; each stage's summary <stage>.json is the file make tracks
# (it is written last, and removed when a stage starts, so a failed stage is re-run).
#
#   make -f pipeline/workflow.mk run BIN=build/bin CT=scan/ [END_CT=insp.nii.gz] OUT=out/patient1
#   make -f pipeline/workflow.mk run BIN=build/bin LABELS=exp_labels.nii.gz [END_LABELS=...] OUT=...
#
# Variables: CT, END_CT (CT at the start and end of inspiration), LABELS, END_LABELS (label maps
# instead of CTs), TUMOR_SEED=x,y,z (mm), SEGMENT_PARAMS=file.json, THREADS.
BIN     ?= build/bin
OUT     ?= out/run
THREADS ?= 2
SAMPLE  ?= sample_ct
SEGMENT_PARAMS ?=
TUMOR_SEED ?=

common = --threads $(THREADS)
seg_opts = $(if $(SEGMENT_PARAMS),--params $(SEGMENT_PARAMS)) $(if $(TUMOR_SEED),--tumor-seed $(TUMOR_SEED))

.PHONY: demo run segment
.DELETE_ON_ERROR:

# ---- demo: the whole chain on the committed phantom -------------------------------------------
SPACING ?= 5
DRIVE   ?= surface
SCENE   ?= $(if $(filter calibrated seed,$(DRIVE)),pipeline/scenes/seed001_inspiration.json,pipeline/scenes/surface_driven.json)
TARGET_OPT = $(if $(filter calibrated seed,$(DRIVE)),,--target-labels $(OUT)/segment_inhale/labels.nii.gz)

demo: $(OUT)/segment_exhale/segment.json $(OUT)/segment_inhale/segment.json $(OUT)/voxelize/voxelize.json \
      $(OUT)/simulate/simulate.json $(OUT)/compare/compare.json
	@echo ""
	@echo "lungmps demo results in $(OUT) (drive: $(DRIVE)):"
	@echo "  report: $(OUT)/compare/report.json; landmark errors $(OUT)/compare/landmark_errors.csv"
	@echo "  plots: $(OUT)/compare/landmark_errors.png, $(OUT)/compare/si_displacement_surface.png"
	@echo "  surfaces (ParaView): $(OUT)/compare/surface_{start,simulated,end}_*.vtp"
	@echo "  inspiration time series (ParaView): $(OUT)/simulate/series.pvd (final state $(OUT)/simulate/final.vtu)"
	@echo "  energy balance: $(OUT)/simulate/energy.csv; run summary: $(OUT)/simulate/simulate.json"
	@echo "  particles (ParaView): $(OUT)/voxelize/particles.vtu"
	@echo "  labels (ITK-SNAP/3D Slicer/ParaView): $(OUT)/segment_exhale/labels.nii.gz, $(OUT)/segment_inhale/labels.nii.gz"
	@echo "  quick looks: $(OUT)/segment_exhale/segment_overview.png, $(OUT)/segment_inhale/segment_overview.png"
	@echo "  summaries: $(OUT)/segment_exhale/segment.json, $(OUT)/segment_inhale/segment.json"

$(OUT)/segment_exhale/segment.json: $(SAMPLE)/exhale_ct.nii.gz $(BIN)/lungmps-segment $(SEGMENT_PARAMS)
	$(BIN)/lungmps-segment --ct $< --out $(@D) $(common) $(seg_opts)

$(OUT)/segment_inhale/segment.json: $(SAMPLE)/inhale_ct.nii.gz $(BIN)/lungmps-segment $(SEGMENT_PARAMS)
	$(BIN)/lungmps-segment --ct $< --out $(@D) $(common) $(if $(SEGMENT_PARAMS),--params $(SEGMENT_PARAMS))

$(OUT)/voxelize/voxelize.json: $(OUT)/segment_exhale/segment.json $(BIN)/lungmps-voxelize
	$(BIN)/lungmps-voxelize --labels $(OUT)/segment_exhale/labels.nii.gz --spacing-mm $(SPACING) --out $(@D) $(common)

$(OUT)/simulate/simulate.json: $(OUT)/voxelize/voxelize.json $(OUT)/segment_inhale/segment.json $(SCENE) $(BIN)/lungmps-simulate
	$(BIN)/lungmps-simulate --particles $(OUT)/voxelize/particles.vtu --scene $(SCENE) $(TARGET_OPT) --out $(@D) $(common)

$(OUT)/compare/compare.json: $(OUT)/simulate/simulate.json $(BIN)/lungmps-compare
	$(BIN)/lungmps-compare --initial $(OUT)/voxelize/particles.vtu --sim $(OUT)/simulate \
	  --start-labels $(OUT)/segment_exhale/labels.nii.gz --end-labels $(SAMPLE)/inhale_labels.nii.gz \
	  --landmarks $(SAMPLE)/landmarks.csv --out $(@D) $(common)

# ---- run: a user's own data --------------------------------------------------------------------
ifneq ($(CT),)
START_LABELS := $(OUT)/segment/labels.nii.gz
$(OUT)/segment/segment.json: $(CT) $(BIN)/lungmps-segment $(SEGMENT_PARAMS)
	$(BIN)/lungmps-segment --ct $(CT) --out $(@D) $(common) $(seg_opts)
$(START_LABELS): $(OUT)/segment/segment.json
else
START_LABELS := $(LABELS)
endif
ifneq ($(END_CT),)
END_LABELS_FILE := $(OUT)/segment_end/labels.nii.gz
$(OUT)/segment_end/segment.json: $(END_CT) $(BIN)/lungmps-segment $(SEGMENT_PARAMS)
	$(BIN)/lungmps-segment --ct $(END_CT) --out $(@D) $(common) $(if $(SEGMENT_PARAMS),--params $(SEGMENT_PARAMS))
$(END_LABELS_FILE): $(OUT)/segment_end/segment.json
else
END_LABELS_FILE := $(END_LABELS)
endif

run: $(START_LABELS) $(END_LABELS_FILE)
	@test -n "$(START_LABELS)" || { echo "make run: give CT=... or LABELS=..." >&2; exit 1; }
	@echo "results in $(OUT)"
