#!/usr/bin/env bash
# Build TSID 1.10 in its own virtual environment, the optional peer of `phasewalk bench -s tsid`.
#
# Usage: scripts/setup_tsid.sh [VENV]     (default: $PHASEWALK_TSID_VENV or ~/.cache/phasewalk/tsid-venv)
#
# Why a separate environment: the `tsid` 1.10.0 wheel is built against pin 4.0.0, and pip compiles
# its `libtsid` dependency against the newest libpinocchio; beside phasewalk's pin 4.1 it imports
# but aborts in `tsid.RobotWrapper` (double free). With pin==4.0.0, libpinocchio==4.0.0 and
# libtsid compiled against them (--no-build-isolation, so the build sees exactly these) it works.
# phasewalk's own dependencies are untouched; the bench runs TSID as a subprocess with this
# environment's python (phasewalk.bench.tsid). Compiling libtsid takes tens of minutes on 2 cores.
set -euo pipefail
venv="${1:-${PHASEWALK_TSID_VENV:-$HOME/.cache/phasewalk/tsid-venv}}"
python3 -m venv "$venv"
pip="$venv/bin/pip"
"$pip" install --upgrade pip
# Build dependencies of libtsid (a cmeel package), installed so that --no-build-isolation sees them.
"$pip" install "pin==4.0.0" "libpinocchio==4.0.0" "cmeel[build]" jrl-cmakemodules cmake \
    cmeel-eigen cmeel-boost cmeel-urdfdom-headers cmeel-urdfdom cmeel-console-bridge \
    cmeel-tinyxml2 eiquadprog numpy
CMEEL_JOBS="${CMEEL_JOBS:-2}" "$pip" install --no-build-isolation "libtsid==1.10.0"
"$pip" install --no-deps "tsid==1.10.0"
"$venv/bin/python" - <<'PY'
import pinocchio, tsid
print("tsid", tsid.__version__ if hasattr(tsid, "__version__") else "?", "pin", pinocchio.__version__)
PY
echo "TSID environment ready: $venv (phasewalk bench finds it there, or set PHASEWALK_TSID_VENV)"
