#!/bin/sh
# Run every benchmark in sequence (about 45 minutes on the 2-core machine), logs and JSON
# in benchmarks/out/. Usage: sh benchmarks/run_all.sh   (from the repository root)
set -e
export PYTHONPATH="${PYTHONPATH:-src}"
PY="${PYTHON:-python}"
mkdir -p benchmarks/out
for b in bench_bandwidth bench_profile bench_preconditioner bench_lognormal bench_heat_capacity bench_film bench_threads; do
    "$PY" "benchmarks/$b.py" 2>&1 | tee "benchmarks/out/$b.log"
done
"$PY" benchmarks/bench_operator.py --lattice-tiles 2>&1 | tee benchmarks/out/bench_operator.log
"$PY" benchmarks/bench_profile.py --kernel tiled --res 316 2>&1 | tee benchmarks/out/bench_profile_tiled.log
"$PY" benchmarks/bench_memory.py --res 100 316 2>&1 | tee benchmarks/out/bench_memory.log
"$PY" benchmarks/bench_end_to_end.py --max-steps 6000 2>&1 | tee benchmarks/out/bench_end_to_end.log
"$PY" benchmarks/bench_3d.py --run 2>&1 | tee benchmarks/out/bench_3d.log
