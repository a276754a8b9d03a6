#!/usr/bin/env bash
# Builds benches/pinocchio/kernels.cpp into target/pinocchio/libavs_pin.so (or the path in
# AVSERVO_PINOCCHIO_LIB, where `cargo bench --bench pinocchio` looks too): Pinocchio
# header-only from the `pin` wheel (its headers in cmeel.prefix/include), Eigen 3.4 from the
# system (`apt-get install libeigen3-dev`, or EIGEN_INCLUDE), -O3 for the portable x86-64
# baseline (avservo's kernels are compiled for it too). CXX (default g++) and CXXFLAGS
# override the compiler and its flags, e.g. CXX=clang++.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
prefix=$(python3 -c 'import pinocchio, pathlib; p = pathlib.Path(pinocchio.__file__).resolve(); print(next(a for a in p.parents if a.name == "cmeel.prefix"))')
eigen=${EIGEN_INCLUDE:-/usr/include/eigen3}
lib=${AVSERVO_PINOCCHIO_LIB:-$root/target/pinocchio/libavs_pin.so}
mkdir -p "$(dirname "$lib")"
"${CXX:-g++}" -std=c++17 -shared -fPIC ${CXXFLAGS:--O3 -DNDEBUG} \
  -DBOOST_MPL_LIMIT_LIST_SIZE=30 -DBOOST_MPL_LIMIT_VECTOR_SIZE=30 \
  -DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS -DBOOST_FUSION_INVOKE_MAX_ARITY=12 \
  -isystem "$eigen" -isystem "$prefix/include" \
  "$here/kernels.cpp" -o "$lib"
echo "$lib"
