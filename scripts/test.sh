#!/usr/bin/env bash
# Runs every gate and test of granrheo, installing first whatever the tests
# need that a fresh Debian machine with Rust lacks (idempotent: installed
# things are skipped). This is the README's test command and what CI runs.
#
# One cargo profile (release) is used for clippy's and the tests' builds, so
# the test binaries and the benchmarked binary are the same code.
set -euo pipefail
cd "$(dirname "$0")/.."

need_cmd() { command -v "$1" >/dev/null 2>&1; }

if ! need_cmd cargo; then
    echo "scripts/test.sh: cargo is not installed (install Rust with rustup first)" >&2
    exit 1
fi
for component in rustfmt clippy; do
    if ! cargo "${component/rustfmt/fmt}" --version >/dev/null 2>&1; then
        rustup component add "$component"
    fi
done

# System packages of the front-end tests: headless Chromium and chromedriver
# (the web viewer test), Mesa's Vulkan driver (kittest's wgpu renderer; it
# falls back to Mesa GL without it), Xvfb (the documented screenshot and UI
# benchmark commands of the real window).
apt_need=()
need_cmd chromium || apt_need+=(chromium)
need_cmd chromedriver || apt_need+=(chromium-driver)
dpkg -s mesa-vulkan-drivers >/dev/null 2>&1 || apt_need+=(mesa-vulkan-drivers libvulkan1)
need_cmd xvfb-run || apt_need+=(xvfb)
python3 -m venv --help >/dev/null 2>&1 || apt_need+=(python3-venv)
if ((${#apt_need[@]})); then
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo=sudo
    echo "== apt-get install ${apt_need[*]}"
    $sudo apt-get update -q
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q "${apt_need[@]}"
fi

# The Rerun tools of the SDK's exact version, for reading recordings back,
# pandas, for the snippets of docs/python.md, and OVITO's Python module,
# which reads the LAMMPS dumps back.
venv="${GRANRHEO_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/granrheo/rerun-venv}"
if ! "$venv/bin/python" -c "import rerun, pandas, ovito, sys; sys.exit(rerun.__version__ != '0.36.3' or pandas.__version__ != '2.3.3' or ovito.version != (3, 17, 0))" 2>/dev/null; then
    echo "== pip install rerun-sdk==0.36.3 pandas==2.3.3 ovito==3.17.0 into $venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "rerun-sdk==0.36.3" "pandas==2.3.3" "ovito==3.17.0"
fi
"$venv/bin/rerun" analytics disable >/dev/null 2>&1 || true
export GRANRHEO_PYTHON="$venv/bin/python" GRANRHEO_RERUN="$venv/bin/rerun"
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp}"

echo "== cargo fmt --check"
cargo fmt --check
echo "== cargo clippy --release --all-targets -- -D warnings"
cargo clippy --release --all-targets -- -D warnings
# The engine and the command line alone, as a maintainer builds them while
# working on them (the front ends are default features).
echo "== cargo clippy --release --no-default-features --all-targets -- -D warnings"
cargo clippy --release --no-default-features --all-targets -- -D warnings
echo "== cargo test --release --no-default-features"
cargo test --release --no-default-features
echo "== cargo test --release"
cargo test --release
