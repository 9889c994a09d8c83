# trav_nav: set-up, tests and the demo on a fresh Debian 12 machine (run as root or with sudo).
#   make demo    the closed-loop demo on the simulated greenhouse
#   make test    lint + unit tests + rostests
# Set-up steps leave stamps in .stamps/ so that a second run does no set-up work.

SHELL := /bin/bash
.SHELLFLAGS := -eo pipefail -c
ROOT := $(abspath $(dir $(lastword $(MAKEFILE_LIST))))
STAMPS := $(ROOT)/.stamps
VENV := $(ROOT)/.venv
WS := $(ROOT)/.ws
PY := $(VENV)/bin/python
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# Extra pip options for torch, e.g. TORCH_INDEX=https://download.pytorch.org/whl/cu128 for CUDA.
TORCH_INDEX ?=

# Debian 12 packages: ROS 1 (Noetic-era) with rosbash (rosrun, roscd) and rosdep (catkin_lint's
# dependency check), offscreen GL for MuJoCo, rviz and Xvfb for rviz screenshots.
APT_PACKAGES := catkin ros-core ros-cmake-modules python3-catkin python3-catkin-pkg catkin-lint rosbash python3-rosdep2 \
  python3-rospy python3-rosbag python3-rostest librostest-dev python3-roslaunch rosout \
  python3-rosnode python3-rostopic python3-rosunit python3-tf2-ros python3-tf2-msgs \
  python3-message-filters python3-sensor-msgs python3-geometry-msgs python3-nav-msgs \
  python3-std-msgs python3-visualization-msgs python3-diagnostic-msgs python3-rosgraph-msgs \
  ros-sensor-msgs ros-geometry-msgs ros-nav-msgs ros-std-msgs ros-visualization-msgs \
  ros-diagnostic-msgs ros-tf2-msgs python3-venv python3-dev python3-pip \
  python3-map-msgs python3-actionlib-msgs python3-std-srvs \
  libosmesa6 libgl1-mesa-dri libegl1 xvfb rviz x11-apps

# move_base: a Noetic robot has it from `apt install ros-noetic-navigation`. Debian 12 packages no
# navigation, so where no move_base is installed the navigation stack is built from source
# (NAVIGATION_SRC: a tarball or a folder; by default the vendored copy beside the clone) into an
# underlay workspace cached outside the clone, keyed by the source's sha256, and reused by every
# clone and CI run on this machine (scripts/build_underlay; ~5 min on 2 cores, once).
NAVIGATION_SRC ?= $(abspath $(ROOT)/../shared/vendor/navigation-1.17.3-9ad6441.tar.gz)
UNDERLAY_CACHE ?= $(or $(XDG_CACHE_HOME),$(HOME)/.cache)/trav_nav
NAV_APT_PACKAGES := libdynamic-reconfigure-config-init-mutex-dev python3-dynamic-reconfigure \
  liblaser-geometry-dev libmap-msgs-dev libmove-base-msgs-dev libmessage-filters-dev \
  libtf2-sensor-msgs-dev libangles-dev libstd-srvs-dev libtf2-eigen-dev python3-std-srvs \
  python3-map-msgs python3-angles libpcl-conversions-dev python3-tf2-geometry-msgs pluginlib-dev \
  libnav-msgs-dev libsensor-msgs-dev libvisualization-msgs-dev python3-move-base-msgs g++ cmake
SYSTEM_MOVE_BASE := $(firstword $(wildcard /usr/share/move_base/package.xml /opt/ros/*/share/move_base/package.xml))

# Environment for every command that runs our code (one home: scripts/env.bash).
RUN_ENV := source $(ROOT)/scripts/env.bash;

.PHONY: FORCE all setup demo test lint unit rostest bench model reproduce map-threshold navigation-report sim-sheet clean

all: test

setup: $(STAMPS)/ws $(STAMPS)/compiled

$(STAMPS)/apt: Makefile
	@mkdir -p $(STAMPS)
	@if ! dpkg -s $(APT_PACKAGES) >/dev/null 2>&1; then \
	  echo "== installing Debian packages"; \
	  $(SUDO) apt-get update -qq; \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $(APT_PACKAGES); \
	fi
	@touch $@

$(STAMPS)/venv: $(STAMPS)/apt requirements.txt
	@echo "== python venv ($(VENV)) with pinned requirements"
	@[ -x $(PY) ] || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	@$(PY) -m pip install -q --disable-pip-version-check $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX) --extra-index-url https://pypi.org/simple) -r requirements.txt
	@touch $@

# $(STAMPS)/underlay holds the underlay's setup.bash (empty: none needed). It is checked on every
# run (cheap once built) and rewritten only when it changes, so the workspace rebuilds only then.
$(STAMPS)/underlay: $(STAMPS)/apt FORCE
	@if [ -n "$(SYSTEM_MOVE_BASE)" ]; then new=; \
	elif [ -e "$(NAVIGATION_SRC)" ]; then \
	  if ! dpkg -s $(NAV_APT_PACKAGES) >/dev/null 2>&1; then \
	    echo "== installing the navigation stack's build dependencies"; \
	    $(SUDO) apt-get update -qq; \
	    DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $(NAV_APT_PACKAGES) >/dev/null; \
	  fi; \
	  new=$$(bash $(ROOT)/scripts/build_underlay "$(NAVIGATION_SRC)" "$(UNDERLAY_CACHE)" | tail -1); \
	else new=; echo "WARNING: no move_base installed and no navigation source at NAVIGATION_SRC=$(NAVIGATION_SRC):" \
	  "the move_base tests will report a skip (on Noetic: apt install ros-noetic-navigation)"; fi; \
	if [ ! -f $@ ] || [ "$$(cat $@)" != "$$new" ]; then echo "$$new" > $@; fi

$(STAMPS)/ws: $(STAMPS)/venv $(STAMPS)/underlay package.xml CMakeLists.txt setup.py scripts/venv_trav_nav
	@echo "== catkin workspace ($(WS))"
	@mkdir -p $(WS)/src
	@ln -sfn $(ROOT) $(WS)/src/trav_nav
	@# A workspace configured against another underlay (or none) keeps that chain in its cache.
	@if [ "$$(cat $(WS)/.underlay 2>/dev/null)" != "$$(cat $(STAMPS)/underlay)" ]; then rm -rf $(WS)/build $(WS)/devel; fi
	@cp $(STAMPS)/underlay $(WS)/.underlay
	@underlay=$$(cat $(STAMPS)/underlay); if [ -n "$$underlay" ]; then source "$$underlay"; fi; \
	  export PATH=$(VENV)/bin:$$PATH; cd $(WS) && catkin_make -DPYTHON_EXECUTABLE=$(VENV)/bin/python3 -DCMAKE_BUILD_TYPE=Release > $(WS)/catkin_make.log 2>&1 \
	  || { tail -40 $(WS)/catkin_make.log; exit 1; }
	@# `trav_nav` in the venv (scripts/venv_trav_nav), and src/ on the venv's path so that
	@# `.venv/bin/python -m trav_nav.cli` works without the workspace sourced
	@install -m 755 $(ROOT)/scripts/venv_trav_nav $(VENV)/bin/trav_nav
	@echo $(ROOT)/src > $$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/trav_nav.pth
	@touch $@

# The default bundle compiled for this machine (AOTInductor, about a minute on 2 cores, once per
# bundle, machine and torch version; kept in ~/.cache/trav_nav/aoti), which the perception node's
# `runtime: auto` runs. Where it cannot be built, the eager runtime runs and set-up goes on.
# The compile recipe is part of the package's name: a change of it (compiled.py, runtime.py)
# needs a new package, or `auto` would fall back to eager.
$(STAMPS)/compiled: $(STAMPS)/ws models/trav_nav_default.bundle src/trav_nav/model/compiled.py src/trav_nav/model/runtime.py
	@echo "== the default bundle compiled for this machine (trav_nav bundle-compile)"
	@if $(RUN_ENV) trav_nav bundle-compile --frames 0; then touch $@; \
	  else echo "WARNING: no compiled bundle: the perception node runs the eager runtime (see README, The model bundle)"; fi

# A rosdep database for catkin_lint without network: Debian's rosdep rules for the ROS packages
# and test/rosdep/keys.yaml for the other keys of package.xml, under $(ROSDEP_HOME) (not ~/.ros),
# with an empty rosdistro index so that nothing is downloaded (its one rosdep view is 'debian'). The
# workspace is sourced for the check, so that the underlay's move_base counts as known.
ROSDEP_HOME := $(WS)/rosdep_home
ROSDEP_ENV := ROS_HOME=$(ROSDEP_HOME) ROSDEP_SOURCE_PATH=$(ROSDEP_HOME)/sources.list.d \
  ROSDISTRO_INDEX_URL=file://$(ROSDEP_HOME)/index-v4.yaml
$(STAMPS)/rosdep: $(STAMPS)/apt test/rosdep/keys.yaml
	@mkdir -p $(ROSDEP_HOME)/sources.list.d
	@printf 'yaml file:///usr/share/python3-rosdep2/debian.yaml debian\nyaml file://$(ROOT)/test/rosdep/keys.yaml\n' \
	  > $(ROSDEP_HOME)/sources.list.d/10-trav-nav.list
	@printf '%%YAML 1.1\n---\ndistributions: {}\ntype: index\nversion: 4\n' > $(ROSDEP_HOME)/index-v4.yaml
	@$(ROSDEP_ENV) rosdep update -q > $(ROSDEP_HOME)/update.log 2>&1 || { cat $(ROSDEP_HOME)/update.log; exit 1; }
	@touch $@

lint: setup $(STAMPS)/rosdep
	@echo "== ruff"
	@$(VENV)/bin/ruff check .
	@echo "== catkin_lint --strict (dependency keys checked against rosdep)"
	@$(RUN_ENV) $(ROSDEP_ENV) catkin_lint --strict -W2 --rosdistro debian $(WS)/src/trav_nav
	@echo

unit: setup
	@echo "== pytest"
	@$(RUN_ENV) cd $(ROOT) && python -m pytest -q test/unit

rostest: setup
	@echo "== rostests"
	@# A machine that has the navigation source must run the move_base tests, not skip them.
	@$(RUN_ENV) if [ -e "$(NAVIGATION_SRC)" ] && ! python -c "import rospkg; rospkg.RosPack().get_path('move_base')" 2>/dev/null; then \
	  echo "move_base is missing although $(NAVIGATION_SRC) exists: the underlay build did not take (make setup)"; exit 1; fi
	@$(RUN_ENV) bash $(ROOT)/test/run_rostests.sh

test: lint unit rostest

# The bundle that demo, reproduce, map-threshold and navigation-report run, and the folder their
# results go to: e.g. `make map-threshold BUNDLE=models/trav_nav_bce.bundle RESULTS=out/bce`.
BUNDLE ?= models/trav_nav_default.bundle
RESULTS ?= out

demo: setup
	@$(RUN_ENV) cd $(ROOT) && python -m trav_nav.cli demo --model $(BUNDLE) --out $(RESULTS)/demo

# The whole manual-annotation-free training on the simulator -> models/trav_nav_default.bundle
# (MODEL_ARGS="--config config/training_bce.yaml": the paper's TEM -> build/model_run_bce/).
model: setup
	@$(RUN_ENV) cd $(ROOT) && python -m trav_nav.cli build-model $(MODEL_ARGS)

# The paper's "Performance of TEM" table and curves from the committed bundles (RETRAIN=1: run the
# default bundle's whole training first, then retrain the segmentation baseline from its work
# folder); then the same table (without Kim et al.) on the training house's later date, on a
# held-out house, both dates, and on three held-out looks of it (REPRODUCE_MORE: house:date or
# house:date:look) -> $(RESULTS)/eval_<house><date>[_look<look>]/. The test sets stay in out/.
REPRODUCE_MORE ?= 0:B 2:A 2:B 2:A:1002 2:A:1003 2:A:1004
reproduce: setup
	@$(RUN_ENV) cd $(ROOT) && $(if $(RETRAIN),python -m trav_nav.cli build-model &&) \
	  python -m trav_nav.cli evaluate --bundle $(BUNDLE) --test-set out/test_A --out $(RESULTS)/eval $(if $(RETRAIN),--retrain) && \
	  for hvl in $(REPRODUCE_MORE); do IFS=: read -r h v l <<< "$$hvl"; name=$$h$$v$${l:+_look$$l}; \
	    python -m trav_nav.cli evaluate --bundle $(BUNDLE) --no-kim --test-house $$h --test-variant $$v \
	      $${l:+--test-look $$l} --test-set out/test_$$name --out $(RESULTS)/eval_$$name || exit 1; done

# Voxel-level traversability of the map vs its threshold, per part (stems, fruit, artificial), on
# house 1 (where the map's threshold was chosen) and house 2 (held out), both dates (~8 min), then
# on held-out looks of house 2, date A (MAP_LOOKS, ~6 min; empty: none) -> $(RESULTS)/map_threshold_looks/.
MAP_HOUSES ?= 1,2
MAP_VARIANTS ?= A,B
MAP_LOOKS ?= 1002,1003,1004
map-threshold: setup
	@$(RUN_ENV) cd $(ROOT) && python -m trav_nav.cli map-threshold --model $(BUNDLE) --houses $(MAP_HOUSES) \
	  --variants $(MAP_VARIANTS) --out $(RESULTS)/map_threshold $(if $(MAP_LOOKS),&& python -m trav_nav.cli map-threshold \
	  --model $(BUNDLE) --houses 2 --variants A --looks $(MAP_LOOKS) --out $(RESULTS)/map_threshold_looks)

# In-process forward-motion experiments (~5 min), forward motion on every path of houses
# FORWARD_HOUSES, both dates (FORWARD_TRIALS per path, about 35 s a trial: 10 -> about 1 h 45 min;
# an interrupted run continues) -> $(RESULTS)/forward_grid/, then subgoal navigation with the real
# move_base through the ROS nodes (~50 trials, about 1 h 15 min on 2 cores) -> $(RESULTS)/navigation/.
FORWARD_HOUSES ?= 0,1,2
FORWARD_TRIALS ?= 10
navigation-report: setup
	@$(RUN_ENV) cd $(ROOT) && python -m trav_nav.cli navigation-report --model $(BUNDLE) --out $(RESULTS)/navigation && \
	  python -m trav_nav.cli forward-grid --model $(BUNDLE) --houses $(FORWARD_HOUSES) --variants A,B \
	    --trials $(FORWARD_TRIALS) --out $(RESULTS)/forward_grid && \
	  python -m trav_nav.cli subgoal-report --bundle $(BUNDLE) --out $(RESULTS)/navigation

sim-sheet: setup
	@$(RUN_ENV) cd $(ROOT) && python -m trav_nav.cli sim-sheet --out out/sim_contact_sheet.png

bench: setup
	@$(RUN_ENV) cd $(ROOT) && for b in bench/bench_*.py; do echo "== $$b"; python $$b; done

clean:
	rm -rf $(STAMPS) $(WS) build out
