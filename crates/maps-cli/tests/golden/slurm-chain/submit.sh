#!/bin/bash
# Submits the job arrays of maps sweep slurm-chain at scale smoke (written by `maps sweep --backend slurm`).
set -euo pipefail
cd "$(dirname "$0")"
job0=$(sbatch --parsable runs.sbatch)
job0=${job0%%;*}
echo "$job0 runs (2 runs)"
job1=$(sbatch --parsable --dependency=afterok:${job0}_0 after-pre-seed0.sbatch)
job1=${job1%%;*}
echo "$job1 after-pre-seed0 (2 runs)"
