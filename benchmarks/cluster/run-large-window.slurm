#!/bin/bash
# Example batch script: a large taplab window on a cluster, LIGGGHTS on many MPI ranks.
#
#   sbatch run-large-window.slurm                 # first submission
#   sbatch run-large-window.slurm                 # resubmit after a time-out: it resumes
#
# taplab itself is one light Python process; every segment (restart_every taps) is one
# `mpirun -np $SLURM_NTASKS liggghts ...` inside this allocation, started from the previous
# segment's restart file. A job killed by the time limit loses at most the current segment:
# resubmitting the same command resumes from the last finished one.
#SBATCH --job-name=taplab-large
#SBATCH --nodes=2
#SBATCH --ntasks-per-node=32
#SBATCH --cpus-per-task=1
#SBATCH --time=24:00:00
#SBATCH --output=taplab-large-%j.out

set -euo pipefail

# Site specific: an OpenMPI and the LIGGGHTS 3.8 built against it, and taplab's venv.
# module load openmpi/4 liggghts/3.8
# source "$HOME/taplab/.venv/bin/activate"

export OMP_NUM_THREADS=1          # LIGGGHTS here is pure MPI
export OPENBLAS_NUM_THREADS=1     # the Python side needs one thread
# the stage cache lets other protocols sharing the preparation/compaction reuse them
export TAPLAB_CACHE="${TAPLAB_CACHE:-$HOME/.cache/taplab/stages}"
# If mpirun is not the right launcher at your site (srun-only clusters), point taplab at a
# wrapper named mpirun earlier on PATH that execs `srun "$@"` without its `-np N` pair.

RUN_DIR="${RUN_DIR:-$PWD/runs/large-window}"
taplab run "$(dirname "$0")/large-window.toml" --np "$SLURM_NTASKS" --out "$RUN_DIR" --quiet

# Analyses are serial and light compared with the run: do them on the login node or here.
taplab analyze "$RUN_DIR"
