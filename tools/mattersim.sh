#!/usr/bin/env bash
# Build the Matterport3D Simulator's Python module (`import MatterSim`) with rendering off, from
# its source, and install it into a virtual environment (`make mattersim` runs this).
#
#   tools/mattersim.sh [SOURCE]
#
# SOURCE (or $MATTERSIM_SRC) is a checkout of github.com/peteanderson80/Matterport3DSimulator
# anywhere on the machine (git clone https://github.com/peteanderson80/Matterport3DSimulator);
# its pybind11 submodule is not needed. Without one, the script says where to get it. The source is copied to $MATTERSIM_BUILD (default .mattersim/) and four changes are
# made to the copy, never to SOURCE, so that it builds on a current Debian/Ubuntu with the
# minimal OpenCV packages and pybind11 from PyPI:
#   1. <opencv2/opencv.hpp> (only in the full OpenCV dev package) -> <opencv2/core.hpp> and
#      <opencv2/imgcodecs.hpp>; NavGraph.hpp also gets the <list> and <map> it relied on;
#   2. CV_LOAD_IMAGE_ANYDEPTH (removed in OpenCV 4) -> cv::IMREAD_ANYDEPTH;
#   3. CMakeLists.txt: pybind11 from its pip package (find_package, not the submodule),
#      opencv_core/opencv_imgcodecs found and linked by name (no OpenCVConfig.cmake), the
#      Python interpreter given, not searched;
#   4. libMatterSim static and position-independent, so that the extension is one
#      self-contained file.
# The module is built with -DOSMESA_RENDERING=ON and used with setRenderingEnabled(False): no
# GPU, no display and no house images are needed to navigate the graphs.
#
# Needs (Debian/Ubuntu; as root or with sudo):
#   apt-get install -y --no-install-recommends build-essential cmake pkg-config \
#     libopencv-core-dev libopencv-imgcodecs-dev libjsoncpp-dev libglm-dev libosmesa6-dev
set -euo pipefail
cd "$(dirname "$0")/.."

SRC="${1:-${MATTERSIM_SRC:-}}"
BUILD="${MATTERSIM_BUILD:-.mattersim}"
VENV="${VENV:-.venv}"
PY="$(cd "$VENV/bin" && pwd)/python"
APT="build-essential cmake pkg-config libopencv-core-dev libopencv-imgcodecs-dev libjsoncpp-dev libglm-dev libosmesa6-dev"

die() { echo "mattersim: $*" >&2; exit 1; }

[ -n "$SRC" ] ||
  die "no simulator source given - get it with 'git clone https://github.com/peteanderson80/Matterport3DSimulator' and pass its folder: make mattersim MATTERSIM_SRC=/path/to/Matterport3DSimulator"

[ -f "$SRC/CMakeLists.txt" ] && [ -d "$SRC/src/lib" ] ||
  die "$SRC is not a Matterport3DSimulator checkout (no CMakeLists.txt and src/lib) - pass its path"
[ -x "$PY" ] || die "no virtual environment at $VENV - run 'make install' first"

missing=""
for tool in cmake make g++ pkg-config; do command -v "$tool" >/dev/null || missing="$missing $tool"; done
for pc in jsoncpp osmesa; do pkg-config --exists "$pc" 2>/dev/null || missing="$missing $pc"; done
[ -f /usr/include/glm/glm.hpp ] || missing="$missing glm"
[ -f /usr/include/opencv4/opencv2/imgcodecs.hpp ] || [ -f /usr/include/opencv2/imgcodecs.hpp ] ||
  missing="$missing opencv2/imgcodecs.hpp"
[ -z "$missing" ] ||
  die "missing:$missing - install them with: apt-get install -y --no-install-recommends $APT"

"$PY" -m pip install --quiet pybind11

rm -rf "$BUILD"
mkdir -p "$BUILD/src"
cp -r "$SRC/CMakeLists.txt" "$SRC/cmake" "$SRC/include" "$SRC/src" "$BUILD/src/"

# The changes: each old text must be found exactly as written, or the build stops.
"$PY" - "$BUILD/src" <<'EOF'
import sys
from pathlib import Path

root = Path(sys.argv[1])
OPENCV = "#include <opencv2/opencv.hpp>"
CORE = "#include <opencv2/core.hpp>\n#include <opencv2/imgcodecs.hpp>"


def change(name, old, new):
    path = root / name
    text = path.read_text()
    if text.count(old) != 1:
        sys.exit(f"mattersim: {name}: expected '{old.splitlines()[0]}' once - "
                 "is SOURCE the simulator at commit 589d091?")
    path.write_text(text.replace(old, new))


change("include/MatterSim.hpp", OPENCV, CORE)
change("include/NavGraph.hpp", OPENCV, CORE + "\n#include <list>\n#include <map>")
change("src/lib/NavGraph.cpp", OPENCV, CORE)
change("src/lib/NavGraph.cpp", "CV_LOAD_IMAGE_ANYDEPTH", "cv::IMREAD_ANYDEPTH")
change("CMakeLists.txt", "find_package(OpenCV REQUIRED)",
       "set(OpenCV_LIBS opencv_core opencv_imgcodecs)\n"
       "find_path(OpenCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)\n"
       "include_directories(${OpenCV_INCLUDE_DIR})")
change("CMakeLists.txt", "add_library(MatterSim SHARED", "add_library(MatterSim STATIC")
change("CMakeLists.txt", "if(OSMESA_RENDERING)\n  target_compile_definitions",
       "set_target_properties(MatterSim PROPERTIES POSITION_INDEPENDENT_CODE ON)\n"
       "if(OSMESA_RENDERING)\n  target_compile_definitions")
change("CMakeLists.txt", "add_subdirectory(pybind11)", "find_package(pybind11 CONFIG REQUIRED)")
change("CMakeLists.txt", "find_package(PythonInterp 3)\nmessage(${PYTHON_EXECUTABLE})\n", "")
change("CMakeLists.txt",
       "unset(PYTHON_EXECUTABLE CACHE)\nfind_program(PYTHON_EXECUTABLE python\n"
       "      PATHS ENV PATH         # look in the PATH environment variable\n"
       "      NO_DEFAULT_PATH        # do not look anywhere else...\n      )\n", "")
EOF

PYBIND11_DIR="$("$PY" -m pybind11 --cmakedir)"
cmake -S "$BUILD/src" -B "$BUILD/cmake" -DCMAKE_BUILD_TYPE=Release -DOSMESA_RENDERING=ON \
  -DCMAKE_POLICY_VERSION_MINIMUM=3.5 -Dpybind11_DIR="$PYBIND11_DIR" \
  -DPYTHON_EXECUTABLE="$PY" -DPython_EXECUTABLE="$PY" -DPYBIND11_FINDPYTHON=OFF \
  > "$BUILD/cmake.log" 2>&1 || { tail -30 "$BUILD/cmake.log" >&2; die "cmake failed (log: $BUILD/cmake.log)"; }
cmake --build "$BUILD/cmake" --target MatterSimPython -j "$(nproc)" > "$BUILD/make.log" 2>&1 ||
  { tail -30 "$BUILD/make.log" >&2; die "the build failed (log: $BUILD/make.log)"; }

SITE="$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["platlib"])')"
shopt -s nullglob
modules=("$BUILD"/cmake/MatterSim*.so)
[ "${#modules[@]}" -eq 1 ] || die "expected one MatterSim*.so in $BUILD/cmake, found ${#modules[@]}"
cp "${modules[0]}" "$SITE/"
"$PY" -c 'import MatterSim; MatterSim.Simulator()' ||
  die "the module was built but does not import"
echo "mattersim: installed $(basename "${modules[0]}") into $SITE" >&2
