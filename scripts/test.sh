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

echo "== cargo fmt --check"
cargo fmt --check
echo "== cargo clippy --release --all-targets -- -D warnings"
cargo clippy --release --all-targets -- -D warnings
echo "== cargo test --release"
cargo test --release
