#!/usr/bin/env bash
# phrod's one entry point for a fresh Debian machine: installs what is missing, then runs.
#
#   bash scripts/dev.sh demo   # the main job: the closed-loop spiral scan (results/spiral_scan.*)
#   bash scripts/dev.sh test   # every test: C++ (ctest) and Python (pytest), then the C++
#                              # tests again under ASan + UBSan and libFuzzer on the C API
#                              # (build/fuzz with Clang 14, else build/sanitize with GCC)
#
# Idempotent: apt packages only when missing (and only as root, or with sudo), the virtual
# environment in .venv only once, the Python dependencies once per pyproject.toml, the C++
# build incremental in build/dev.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"
job="${1:-}"
case "$job" in
  demo|test) ;;
  *) echo "usage: bash scripts/dev.sh {demo|test}" >&2; exit 2 ;;
esac
shift || true

say() { printf '== %s\n' "$*" >&2; }

# ---- 1. System packages (Debian) ------------------------------------------------------------
apt_packages=(libsundials-dev libeigen3-dev libgtest-dev clang-format chromium)
# Clang and its libFuzzer runtime for the test job's fuzzing leg (the C API's libFuzzer targets).
[ "$job" = test ] && apt_packages+=(clang-14 libclang-rt-14-dev)
command -v g++ >/dev/null 2>&1 || apt_packages+=(g++)
command -v python3 >/dev/null 2>&1 || apt_packages+=(python3 python3-dev)
python3 -m venv --help >/dev/null 2>&1 || apt_packages+=(python3-venv)
missing=()
for package in "${apt_packages[@]}"; do
  dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed" \
    || missing+=("$package")
done
if ((${#missing[@]})); then
  if [ "$(id -u)" -eq 0 ]; then sudo=""; elif command -v sudo >/dev/null; then sudo="sudo"; else
    echo "phrod: missing Debian packages: ${missing[*]}; run as root or install them." >&2
    exit 1
  fi
  say "installing Debian packages: ${missing[*]}"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends \
    "${missing[@]}" >/dev/null
fi

# ---- 2. Virtual environment and Python dependencies ------------------------------------------
if [ ! -x .venv/bin/python ]; then
  say "creating .venv"
  python3 -m venv .venv
fi
python=.venv/bin/python
deps_stamp=".venv/.phrod-deps-$(sha1sum pyproject.toml | cut -c1-12)"
if [ ! -f "$deps_stamp" ]; then
  say "installing Python build and test dependencies into .venv"
  $python -m pip install -q --upgrade pip
  $python -m pip install -q "scikit-build-core>=0.10" "pybind11>=2.12" cmake ninja \
    "numpy>=1.22" "scipy>=1.9" "matplotlib>=3.5" "tqdm>=4.60" "pytest>=7" \
    "dask[distributed]>=2023.1" "ruff>=0.5" "control>=0.9" "hypothesis>=6" \
    "scikit-image>=0.19" "fmpy>=0.3" "fastapi>=0.110" "uvicorn>=0.30" "websockets>=13" \
    "httpx2" "plotly>=5" "playwright>=1.40" "threadpoolctl>=3"
  rm -f .venv/.phrod-deps-*
  touch "$deps_stamp"
fi

# ---- 3. The package: C++ core, module, C++ tests and benchmarks, in build/dev ------------------
say "building phrod (incremental, build/dev)"
export CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-2}"
$python -m pip install -q --no-build-isolation --no-deps -e . \
  -Cbuild-dir=build/dev \
  -Ccmake.define.PHROD_BUILD_TESTS=ON \
  -Ccmake.define.PHROD_BUILD_BENCHMARKS=ON

# ---- 4. The job ---------------------------------------------------------------------------------
case "$job" in
  test)
    status=0
    say "Python lint (ruff: pyflakes, import order, bugbear, line length)"
    .venv/bin/ruff check python tests/python benchmarks || status=1
    say "C/C++ format (clang-format, .clang-format)"
    bash scripts/check_format.sh || status=1
    say "C++ tests (ctest)"
    .venv/bin/ctest --test-dir build/dev --output-on-failure -j2 || status=1
    # phrod_embedded alone, configured with SUNDIALS unfindable: what a controller target builds.
    say "embedded library without SUNDIALS (build/embedded: its C++ tests and the C program)"
    { .venv/bin/cmake -S . -B build/embedded -G Ninja -DCMAKE_MAKE_PROGRAM="$repo/.venv/bin/ninja" \
        -DPHROD_EMBEDDED_ONLY=ON \
        -DPHROD_BUILD_TESTS=ON -DCMAKE_DISABLE_FIND_PACKAGE_SUNDIALS=ON >/dev/null \
      && .venv/bin/cmake --build build/embedded -j2 >/dev/null \
      && .venv/bin/ctest --test-dir build/embedded --output-on-failure -j2; } || status=1
    say "Python tests (pytest)"
    $python -m pytest tests/python "$@" || status=1
    # The C++ tests and the C program again under AddressSanitizer + UndefinedBehaviorSanitizer:
    # by default phrod_embedded alone (the controller, its C API, the randomised C API harness
    # at 300,000 steps per law, the sample log, the interruption poll, the actuator operators,
    # the C programs): what runs on a target and takes untrusted input, and cheap enough for CI.
    # PHROD_SANITIZE_ALL=1 sanitizes phrod_core's tests too (rod, integrators, closed loop,
    # simulated rig and its fault injection): about an hour to build on a loaded 2-core machine.
    # -O1 -g1 (line tables) keeps the build short and the tests fast; Eigen's assertions stay on.
    # With Clang 14 there, one Clang build (build/fuzz) serves these tests and libFuzzer on the
    # C API (tests/fuzz: the one-axis and the two-axis controller), PHROD_FUZZ_SECONDS each
    # (default 30; the corpus grows in build/fuzz/corpus_* across local runs; a crash, a
    # non-finite or out-of-range voltage aborts and fails the job, leaving build/fuzz/crash-*).
    # Without Clang, GCC builds the tests alone in build/sanitize.
    sanitize_started=$SECONDS
    sanitize_flags="-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined"
    if [ "${PHROD_SANITIZE_ALL:-0}" = 1 ]; then
      sanitize_scope=(-DPHROD_EMBEDDED_ONLY=OFF)
    else
      sanitize_scope=(-DPHROD_EMBEDDED_ONLY=ON -DCMAKE_DISABLE_FIND_PACKAGE_SUNDIALS=ON)
    fi
    if command -v clang++-14 >/dev/null 2>&1; then
      sanitize_dir=build/fuzz
      sanitize_compilers=(-DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_C_COMPILER=clang-14
                          -DPHROD_BUILD_FUZZERS=ON)
      say "C++ tests under AddressSanitizer + UndefinedBehaviorSanitizer, and libFuzzer on the C API (Clang, $sanitize_dir)"
    else
      sanitize_dir=build/sanitize
      sanitize_compilers=()
      say "C++ tests under AddressSanitizer + UndefinedBehaviorSanitizer (GCC, $sanitize_dir)"
    fi
    sanitize_built=0
    { .venv/bin/cmake -S . -B "$sanitize_dir" -G Ninja -DCMAKE_MAKE_PROGRAM="$repo/.venv/bin/ninja" \
        "${sanitize_scope[@]}" "${sanitize_compilers[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
        -DPHROD_BUILD_TESTS=ON -DPHROD_BUILD_PYTHON=OFF -DPHROD_BUILD_BENCHMARKS=OFF \
        -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g1" -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
        -DCMAKE_C_FLAGS="$sanitize_flags" -DCMAKE_CXX_FLAGS="$sanitize_flags" \
        -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null \
      && .venv/bin/cmake --build "$sanitize_dir" -j2 >/dev/null && sanitize_built=1 \
      && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1 \
         UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 PHROD_HARNESS_STEPS=300000 \
         .venv/bin/ctest --test-dir "$sanitize_dir" --output-on-failure -j2; } || status=1
    say "sanitizer tests: $((SECONDS - sanitize_started)) s (build included)"
    if [ ${#sanitize_compilers[@]} -gt 0 ]; then
      fuzz_started=$SECONDS
      say "libFuzzer on the C API ($sanitize_dir, ${PHROD_FUZZ_SECONDS:-30} s per target)"
      for target in c_api xy_c_api; do
        [ "$sanitize_built" = 1 ] && [ -x "$sanitize_dir/phrod_fuzz_$target" ] \
          || { status=1; continue; }
        mkdir -p "$sanitize_dir/corpus_$target"
        (cd "$sanitize_dir" && "./phrod_fuzz_$target" -max_total_time="${PHROD_FUZZ_SECONDS:-30}" \
          -rss_limit_mb=2048 -print_final_stats=1 "corpus_$target" 2>&1 \
          | grep -E "^(stat::number_of_executed_units|stat::peak_rss_mb)|ERROR|SUMMARY" \
          | sed "s/^/  $target: /") || true
        # libFuzzer exits non-zero on a finding and leaves crash-* behind.
        if compgen -G "$sanitize_dir/crash-*" >/dev/null || compgen -G "$sanitize_dir/leak-*" >/dev/null; then
          status=1
        fi
      done
      say "fuzzing: $((SECONDS - fuzz_started)) s"
    else
      say "libFuzzer skipped: clang++-14 is not installed (apt-get install clang-14 libclang-rt-14-dev)"
    fi
    exit $status
    ;;
  demo)
    mkdir -p results
    say "main job: closed-loop spiral scan (fibre + PT230.94 tube + IDA-PBC, thesis Figs. 28/29)"
    .venv/bin/phrod scan spiral --plot results/spiral_scan.png --csv results/spiral_scan.csv \
      --summary results/spiral_scan.json "$@"
    say "what a scan images: a 1 s spiral frame of a bar chart (phrod image; results/spiral_image.*)"
    .venv/bin/phrod image --pattern spiral --target usaf --plot results/spiral_image.png \
      --summary results/spiral_image.json
    ;;
esac
