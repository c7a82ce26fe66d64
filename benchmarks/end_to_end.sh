#!/usr/bin/env bash
# The same job in granjax and in the LAMMPS peer, end to end, on this machine's cores:
# 8 assemblies of the paper scene, compaction, then 250,000 shear steps at increment 1e-6 and
# dt 0.1 t_c. granjax: one `granjax shear` call with an empty compile cache, then again with
# the cache it left (warm). LAMMPS: 8 runs of the peer (gen_init.py, prep.in, shear.in with
# -var dtfac 0.1 -var erate_step 1e-6 -var nsteps 250000), two serial runs at a time. Also the
# yardstick: the peer's shear stage on 2 MPI ranks (50,000 steps, increment 1e-6, its dt).
#
# usage: benchmarks/end_to_end.sh LAMMPS_VENV [WORK] [--peer-compaction]
#   LAMMPS_VENV: a venv with `pip install "lammps[mpi]"` (../shared/peers/lammps/README.md)
#   --peer-compaction: also run granjax with --compaction peer (the critical-state comparison
#     of the two compaction protocols, experiments/paired_runs.py compares the two)
# The last line printed is one JSON object with the walls (seconds) and the yardstick rate.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PEER="$HERE/../shared/peers/lammps"
VENV="$(cd "$1" && pwd)"; WORK="${2:-$(mktemp -d)}"; PEERCOMP="${3:-}"
GRANJAX="${GRANJAX:-granjax}"
export LD_LIBRARY_PATH="$VENV/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
mkdir -p "$WORK"; cd "$WORK"
now() { date +%s.%N; }
since() { python3 -c "import sys; print(round(float(sys.argv[2]) - float(sys.argv[1]), 1))" "$1" "$(now)"; }

# the yardstick: LAMMPS shear, 2 MPI ranks
cp "$PEER"/*.in .
"$VENV/bin/python" "$PEER/gen_init.py" --seed 1 -o y.data >/dev/null
OMP_NUM_THREADS=1 "$VENV/bin/lmp" -in prep.in -log y_prep.log -screen none -var data y.data \
    -var restart y.restart
OMP_NUM_THREADS=1 "$VENV/bin/mpirun" -np 2 "$VENV/bin/lmp" -in shear.in -log y_shear.log \
    -screen none -var restart y.restart -var nsteps 50000 -var erate_step 1e-6
LOOP=$(awk '/^Loop time/{print $4}' y_shear.log | tail -1)
RATE=$(python3 -c "print(676 * 50000 / $LOOP)")

JOB=(shear --assemblies 8 --increment 1e-6 --dt-ratio 0.1 --strain 0.25 --quiet)
rm -rf cache; t0=$(now)
XDG_CACHE_HOME="$WORK/cache" "$GRANJAX" "${JOB[@]}" --out granjax_cold
COLD=$(since "$t0"); t0=$(now)
XDG_CACHE_HOME="$WORK/cache" "$GRANJAX" "${JOB[@]}" --out granjax_warm
WARM=$(since "$t0")
PEERWALL=null
if [ "$PEERCOMP" = "--peer-compaction" ]; then
    t0=$(now)
    XDG_CACHE_HOME="$WORK/cache" "$GRANJAX" "${JOB[@]}" --compaction peer --out granjax_peer
    PEERWALL=$(since "$t0")
fi

one() {  # one LAMMPS run: seed $1
    mkdir -p "lmp_$1"; cd "lmp_$1"; cp "$PEER"/*.in .
    "$VENV/bin/python" "$PEER/gen_init.py" --seed "$1" -o init.data >/dev/null
    OMP_NUM_THREADS=1 "$VENV/bin/lmp" -in prep.in -log prep.log -screen none \
        -var data init.data -var restart compacted.restart
    OMP_NUM_THREADS=1 "$VENV/bin/lmp" -in shear.in -log shear.log -screen none \
        -var restart compacted.restart -var dtfac 0.1 -var erate_step 1e-6 -var nsteps 250000
}
export -f one; export PEER VENV
t0=$(now)
seq 1 8 | xargs -P 2 -I{} bash -c 'one {}'
LMP=$(since "$t0")
echo "{\"lammps_mpi2_rate\": $RATE, \"granjax_cold_s\": $COLD, \"granjax_warm_s\": $WARM, \"granjax_peer_compaction_s\": $PEERWALL, \"lammps_8_runs_s\": $LMP, \"ratio_cold\": $(python3 -c "print(round($LMP / $COLD, 3))")}"
