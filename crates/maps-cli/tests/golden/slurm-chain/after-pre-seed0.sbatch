#!/bin/bash
# maps sweep slurm-chain at scale smoke: array `after-pre-seed0`, 2 run(s), each after run 0 (pre-seed0).
# Written by `maps sweep --backend slurm`; submitted by submit.sh beside it.
#SBATCH --job-name=maps-slurm-chain-after-pre-seed0
#SBATCH --array=2,3
#SBATCH --chdir=<CWD>
#SBATCH --output=<ROOT>/slurm-chain/logs/slurm-%A_%a.out
#SBATCH --comment=maps-sweep:<ROOT>/slurm-chain
#SBATCH --open-mode=append
#SBATCH --requeue
#SBATCH --signal=B:TERM@120
#SBATCH --kill-on-invalid-dep=yes
#SBATCH --partition=gpu
#SBATCH --time=2:00:00
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --gres=gpu:1
#SBATCH --exclude=node7

# Run index (the array task id) → run id.
declare -A runs=( [2]=maps-seed0 [3]=maps-seed1 )
run=${runs[$SLURM_ARRAY_TASK_ID]}
log=<ROOT>/slurm-chain/logs/"$run".log
echo "$(date '+%F %T') job $SLURM_JOB_ID (${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}, restart ${SLURM_RESTART_COUNT:-0}) on $(hostname): run $run, output in $log"
exec <MAPS> sweep <FILE> --scale smoke --root <ROOT> --index "$SLURM_ARRAY_TASK_ID" --requeue >>"$log" 2>&1
