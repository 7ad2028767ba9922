#!/bin/bash
# Example batch script: N independent packs of one protocol as a SLURM job array, one replica
# per array task, each on its own core(s).
#
#   sbatch --array=1-8 run-replicas.slurm                      # 8 packs, all at once
#   sbatch --array=1-8%4 run-replicas.slurm                    # ... at most 4 at a time
#   sbatch --array=1-8 run-replicas.slurm                      # resubmit: each task resumes
#
# Task K runs `taplab run P --replicas N --replica K --out OUT`: the same directory layout as
# `taplab run P --replicas N --out OUT` on one machine (OUT/replicas.json, OUT/replica=K), the
# same seed for replica K (derived from the protocol's, replica 1 keeps it), so a set can be
# started on a workstation and finished on a cluster, or the other way round. A task killed by
# its time limit loses at most the segment it was in; a finished replica returns at once.
#
# N is REPLICAS (default: the array's highest index), the same for every task and
# submission: it is recorded in OUT/replicas.json, and K must lie in 1..N. Choose the set with
#   sbatch --export=ALL,PROTOCOL=my.toml,REPLICAS=8,OUT=$PWD/runs/my-set --array=1-8 run-replicas.slurm
# Submit the analysis after the array:
#
#   jid=$(sbatch --parsable --array=1-8 run-replicas.slurm)
#   sbatch --dependency=afterok:$jid --wrap "taplab analyze $OUT && taplab fit $OUT && taplab report $OUT"
#
#SBATCH --job-name=taplab-replicas
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=12:00:00
#SBATCH --output=taplab-replicas-%A_%a.out

set -euo pipefail

# Site specific: an OpenMPI and the LIGGGHTS 3.8 built against it, and taplab's venv.
# module load openmpi/4 liggghts/3.8
# source "$HOME/taplab/.venv/bin/activate"

export OMP_NUM_THREADS=1          # LIGGGHTS here is pure MPI
export OPENBLAS_NUM_THREADS=1     # the Python side needs one thread
# Replicas differ in their preparation, so they share no stage; a shared cache still lets a
# later protocol with the same scene and first stages reuse each replica's preparation.
export TAPLAB_CACHE="${TAPLAB_CACHE:-$HOME/.cache/taplab/stages}"

PROTOCOL="${PROTOCOL:-default}"                  # a shipped protocol name or a .toml file
REPLICAS="${REPLICAS:-${SLURM_ARRAY_TASK_MAX:?submit as an array, e.g. --array=1-8}}"
OUT="${OUT:-$PWD/runs/${PROTOCOL##*/}-replicas}"
# One rank per replica unless the pack is large enough to split (see README.md, "Replicas or
# MPI?"); with --np R, ask for --ntasks=R above.
NP="${SLURM_NTASKS:-1}"

taplab run "$PROTOCOL" --replicas "$REPLICAS" --replica "$SLURM_ARRAY_TASK_ID" \
    --np "$NP" --out "$OUT" --quiet
