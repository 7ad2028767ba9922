#!/bin/bash
# Example batch script: the packs of one campaign cell as a SLURM job array, one pack per task.
#
#   sbatch --array=1-4 --export=ALL,CAMPAIGN=convergence,CELL=dt0.3 campaign.slurm
#   sbatch --array=2,4 --export=ALL,CAMPAIGN=fig3,CELL=taps=120 campaign.slurm   # two packs
#
# Task K runs `taplab campaign run CAMPAIGN --cell CELL --pack K`: pack K of the cell (replica
# K of its protocol, the same seed as on any machine), into RUNS/CAMPAIGN/CELL/replica=K, then
# analyses and fits it and files its record in LEDGER/CAMPAIGN/CELL/ (one file per pack: tasks
# never write the same file). A task killed by its time limit loses at most the segment it
# was in: resubmit the same array to resume. A pack already recorded is run again and its
# record compared with the one there (a second record that differs is kept beside it and
# reported by `taplab campaign status`). Commit LEDGER when the array is done:
#
#   jid=$(sbatch --parsable --array=1-4 --export=ALL,CAMPAIGN=convergence,CELL=base campaign.slurm)
#   sbatch --dependency=afterany:$jid --wrap "taplab campaign report convergence"
#
#SBATCH --job-name=taplab-campaign
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --time=12:00:00
#SBATCH --output=taplab-campaign-%A_%a.out

set -euo pipefail

# Site specific: an OpenMPI and the LIGGGHTS 3.8 built against it, and taplab's venv.
# module load openmpi/4 liggghts/3.8
# source "$HOME/taplab/.venv/bin/activate"

export OMP_NUM_THREADS=1          # LIGGGHTS here is pure MPI
export OPENBLAS_NUM_THREADS=1     # the Python side needs one thread
# the cells of a campaign share their compacted packs (stage keys): with the cache on a shared
# file system, a knob's pack K starts from the base cell's pack K instead of preparing it again
export TAPLAB_CACHE="${TAPLAB_CACHE:-$HOME/.cache/taplab/stages}"

CAMPAIGN="${CAMPAIGN:?export CAMPAIGN (a shipped campaign or a campaign file)}"
CELL="${CELL:?export CELL (a cell of the campaign)}"
LEDGER="${LEDGER:-$PWD/ledger}"   # the repository's ledger/, to be committed
RUNS="${RUNS:-$PWD/runs}"
TAPLAB="${TAPLAB:-taplab}"
# one rank per pack unless the pack is large enough to split; with --np R ask --ntasks=R
NP="${SLURM_NTASKS:-1}"

# the allocation's time limit is the budget: start the pack whatever its estimate
"$TAPLAB" campaign run "$CAMPAIGN" --cell "$CELL" --pack "$SLURM_ARRAY_TASK_ID" \
    --budget "${BUDGET:-1000h}" --overrun --jobs 1 --np "$NP" \
    --ledger "$LEDGER" --runs "$RUNS"
