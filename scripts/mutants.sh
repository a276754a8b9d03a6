#!/usr/bin/env bash
# Mutation testing of the control core with cargo-mutants (docs/mutants.md). Not part of .ci/run.
#
#   bash scripts/mutants.sh                     # every core mutant (about a day here, docs/mutants.md)
#   bash scripts/mutants.sh --shard 3/40        # one fortieth of them (about 40 minutes here)
#   bash scripts/mutants.sh --in-diff <(git diff main)   # only mutants in the lines you changed
#   bash scripts/mutants.sh --re 'Bounds::'     # any cargo-mutants filter or option
#   MISSED=mutants.out/missed.txt bash scripts/mutants.sh   # exactly the mutants listed there
#
# The files, the exclusions and the test binaries are in .cargo/mutants.toml. Results go to
# mutants.out/ (outcomes.json, caught.txt, missed.txt, unviable.txt, timeout.txt).
#
# Builds use the release profile with LTO off, 16 codegen units, incremental compilation and
# opt-level 1 for avservo (dependencies keep opt-level 3). A mutant in generic code (the
# tracker, the pinv kernels) then costs ~30-40 s to build, one in non-generic code ~5-10 s;
# a caught mutant's tests stop at the first failure (~0.3 s), a missed one's take ~5 s
# (docs/mutants.md has the measurements).
set -euo pipefail
cd "$(dirname "$0")/.."

# pinned: the version this was measured with (cargo install cargo-mutants --version 27.1.0 --locked)
MUTANTS_VERSION=27.1.0
if ! have=$(cargo mutants --version 2>/dev/null); then
    echo "cargo-mutants is not installed: cargo install cargo-mutants --version $MUTANTS_VERSION --locked" >&2
    exit 2
fi
case "$have" in
*"$MUTANTS_VERSION"*) ;;
*) echo "warning: measured with cargo-mutants $MUTANTS_VERSION, found: $have" >&2 ;;
esac

export CARGO_PROFILE_RELEASE_LTO=off
export CARGO_PROFILE_RELEASE_CODEGEN_UNITS=16
export CARGO_PROFILE_RELEASE_INCREMENTAL=true
export CARGO_PROFILE_RELEASE_OPT_LEVEL=1
# With one job, every scratch copy of the tree builds into one target directory of its own,
# reused across runs (the dependencies are built once). Never your usual CARGO_TARGET_DIR: the
# lib's file name has no hash, so a mutant's build would overwrite the one your tests link.
# With several jobs each copy needs its own target directory (the default of cargo-mutants).
unset CARGO_TARGET_DIR
if [ "${JOBS:-1}" = 1 ]; then
    export CARGO_TARGET_DIR=${MUTANTS_TARGET_DIR:-$PWD/target/mutants}
fi

# The tests each mutant builds and runs: the unit tests (--lib: they reach private kernels such
# as pinv's fixed/dynamic dispatch and the 2x2 closed form; ~0-3 s more a mutant, as the lib's
# test build runs beside the rlib's) and the one integration-test binary tests/core (every
# Rust integration test), passed to every cargo invocation, so that a mutant builds only these
# (not the benches or examples). Override with e.g. TESTS="--test core".
read -r -a tests <<<"${TESTS:---lib --test core}"
cargo_args=()
for a in "${tests[@]}"; do cargo_args+=("--cargo-arg=$a"); done

# Fail fast inside a test binary: cargo-mutants needs one failing test, not all of them, and
# libtest (Rust >= 1.92; older toolchains fail the baseline, use FAIL_FAST=0) stops a binary at
# its first failure with `-Zunstable-options --fail-fast`. On a stable toolchain the harness
# takes that unstable option only with RUSTC_BOOTSTRAP=1. It changes none of avservo's code,
# but dependencies' build scripts that probe for nightly features (thiserror, proc-macro2)
# may take their nightly path, so switching FAIL_FAST rebuilds the dependencies once (in this
# script's own target directory, none of yours). FAIL_FAST=0 runs every test of a binary, as
# plain `cargo test` does. Arguments after `--` on this command line go to the test binaries.
test_args=()
if [ "${FAIL_FAST:-1}" = 1 ]; then
    export RUSTC_BOOTSTRAP=1
    test_args=(--cargo-test-arg=-- --cargo-test-arg=-Zunstable-options --cargo-test-arg=--fail-fast)
fi

# MISSED=<a missed.txt of an earlier run>: run exactly those mutants again (after new tests,
# or after a first pass with TESTS="--test core", which skips building the unit tests, to
# give the few it missed the unit tests too). Their names carry line numbers: the source must
# be the one that run mutated. It replaces the config's selection (take no other filter with
# it) and keeps its timeouts. A relative path is taken from the repository's root.
select_args=()
if [ -n "${MISSED:-}" ]; then
    if [ ! -f "$MISSED" ] || [ ! -s "$MISSED" ]; then
        echo "MISSED=$MISSED: expected a non-empty missed.txt of a cargo-mutants run" >&2
        exit 2
    fi
    if ! sel=$(python3 - "$MISSED" <<'PY'
import re, sys
names = [line.strip() for line in open(sys.argv[1], encoding="utf-8") if line.strip()]
for f in sorted({n.split(":", 1)[0] for n in names}):
    print("--file=" + f)
print("--re=^(" + "|".join(re.escape(n) for n in names) + ")$")
PY
    ); then
        echo "MISSED=$MISSED: could not read the mutant names (python3 is needed)" >&2
        exit 2
    fi
    mapfile -t select_args <<<"$sel"
    case "${select_args[-1]}" in
    --re=*) ;;
    *)
        echo "MISSED=$MISSED: no mutant names found" >&2
        exit 2
        ;;
    esac
    select_args=(--no-config --timeout-multiplier=3 --minimum-test-timeout=60 "${select_args[@]}")
    want=$(grep -c . "$MISSED")
    found=$(cargo mutants --list "${select_args[@]}" | grep -c . || true)
    if [ "$found" != "$want" ]; then
        echo "warning: MISSED=$MISSED lists $want mutants, the source has $found of them" \
            "(the file's code moved since that run?)" >&2
    fi
fi
mkdir -p "${OUT:-.}"

exec nice -n "${NICE:-10}" cargo mutants \
    --profile release \
    --cargo-arg=--config='profile.release.package."*".opt-level=3' \
    "${cargo_args[@]}" \
    "${test_args[@]}" \
    ${JOBS:+--jobs "$JOBS"} \
    --baseline "${BASELINE:-run}" \
    --output "${OUT:-.}" \
    "${select_args[@]}" \
    "$@"
