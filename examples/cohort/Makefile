# A cohort of hearts with make: every subject of SUBJECTS (one closed surface
# SUBJECTS/NAME.vtp each) is built into BUILD/NAME/, one target per step, so
#   make -j 4                      builds them in parallel,
#   an interrupted build resumes where it stopped (finished targets are kept;
#   cardiomesh writes every file atomically, so a killed step leaves no target),
#   a failing subject fails only its own targets (the build goes on: make -k),
#   and a summary table ends the run (`make summary` prints it again).
#
#   make -C examples/cohort SUBJECTS=/data/hearts BUILD=/scratch/build -j 8
#   make -C examples/cohort subject-NAME      # one subject only
#
# Steps per subject (logs in BUILD/NAME/logs/STEP.log):
#   repaired.vtp  repair (merge duplicates, orient, reject what cannot be fixed)
#   tets.vtu      tetmesh (conforming; size H mm)
#   tets.msh      convert to Gmsh (tags as physical groups)
#   tets.png      render (clipped, coloured by tag)
SUBJECTS ?= subjects
BUILD ?= build
H ?= 2.5
CARDIOMESH ?= cardiomesh
TAGS_ARRAY ?=
SELF := $(abspath $(lastword $(MAKEFILE_LIST)))
HERE := $(dir $(SELF))
STEP := $(HERE)step.sh
TA := $(if $(TAGS_ARRAY),--tags-array $(TAGS_ARRAY),)

NAMES := $(sort $(basename $(notdir $(wildcard $(SUBJECTS)/*.vtp))))
FINAL_STEPS ?= tets.msh tets.png
FINAL := $(foreach s,$(NAMES),$(addprefix $(BUILD)/$(s)/,$(FINAL_STEPS)))

.PHONY: all build summary clean $(addprefix subject-,$(NAMES))
.SUFFIXES:
.DELETE_ON_ERROR:
.SECONDARY:

all:
	@$(MAKE) --no-print-directory -f $(SELF) -k build; status=$$?; \
	$(MAKE) --no-print-directory -f $(SELF) summary; exit $$status

build: $(FINAL)

$(addprefix subject-,$(NAMES)): subject-%: $(addprefix $(BUILD)/%/,$(FINAL_STEPS))

$(BUILD)/%/repaired.vtp: $(SUBJECTS)/%.vtp
	@$(STEP) $@ repair -- $(CARDIOMESH) repair $< -o $@ $(TA)

$(BUILD)/%/tets.vtu: $(BUILD)/%/repaired.vtp
	@$(STEP) $@ tetmesh -- $(CARDIOMESH) tetmesh $< -o $@ --size $(H)

$(BUILD)/%/tets.msh: $(BUILD)/%/tets.vtu
	@$(STEP) $@ convert -- $(CARDIOMESH) convert $< $@

$(BUILD)/%/tets.png: $(BUILD)/%/tets.vtu
	@$(STEP) $@ render -- $(CARDIOMESH) render $< -o $@ --clip $(CLIP) --size 480,360

# the clip plane through the origin, normal +y (override: CLIP=X,Y,Z:NX,NY,NZ)
CLIP ?= 0,0,0:0,1,0

summary:
	@$(HERE)summary.sh $(BUILD) $(SUBJECTS) repaired.vtp tets.vtu $(FINAL_STEPS)

clean:
	rm -rf $(BUILD)
