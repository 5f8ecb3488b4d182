#!/bin/bash
# One training replicate of the anchored student's last stage (distil_replicates.py says why and how it is scored):
#   bash docs/experiments/distil_replicate.sh b     (fine-tune seed 1)   or   c   (fine-tune seed 2)
# Rounds 8-10 from round 7's net (/tmp/anc/net_a7.pt and rows_a1-a7, rows_a6t, rows_a7t: distil_anchor.py), each
# round: the last net on 10,000 fresh tuning runs, the teacher on its tail (rows x5), its near tail (x2) and 80
# normal runs, then a fine-tune on every row so far. About 75 CPU-minutes a replicate on one core, plus 15 to score.
# Written after the runs, from the two scripts that made them (the same commands, run ranges and seeds, the pick rule
# as a one-off file, scoring as a second script); this script itself was not run end to end.
set -e
cd "$(dirname "$0")/../.."
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 FIPWC_THREADS=1 PYTHONPATH=docs/experiments
P=".venv/bin/python docs/experiments/distil_anchor.py"
E=".venv/bin/python docs/experiments/distil_eval.py"
K=".venv/bin/python docs/experiments/distil_replicates.py"
REP=$1; D=/tmp/anc; Q=/tmp/rep_$REP; L=$Q/rep.log; mkdir -p $Q
R="$D/rows_a1a.npz $D/rows_a1b.npz $D/rows_a2a.npz $D/rows_a2b.npz $D/rows_a3a.npz $D/rows_a3b.npz $D/rows_a4a.npz $D/rows_a4b.npz $D/rows_a5a.npz $D/rows_a5b.npz $D/rows_a6a.npz $D/rows_a6b.npz $D/rows_a7a.npz $D/rows_a7b.npz"
T="$D/rows_a6t.npz*5 $D/rows_a7t.npz*5"
round() {  # round NAME NET SEARCH_SEED_A RANGE_A SEARCH_SEED_B RANGE_B NORMAL_SEED NORMAL_RANGE FINE_TUNE_SEED
  k=$1; N=$2
  echo "== round $k from $N: search $3 $4 and $5 $6, normal $7 $8" >> $L
  $E run $N $3 $4 none $Q/s${k}_a.npz >> $L 2>&1
  $E run $N $5 $6 none $Q/s${k}_b.npz >> $L 2>&1
  for h in a b; do
    s=$3; [ $h = b ] && s=$5
    $K pick $Q/s${k}_${h}.npz $Q/l${k}_${h} >> $L
    if [ -s $Q/l${k}_${h}_t.txt ]; then
      $P collect $s "$(cat $Q/l${k}_${h}_t.txt)" 0.0 10 $Q/rows_${k}t${h}.npz $N >> $L 2>&1; T="$T $Q/rows_${k}t${h}.npz*5"
    fi
    if [ -s $Q/l${k}_${h}_n.txt ]; then
      $P collect $s "$(cat $Q/l${k}_${h}_n.txt)" 0.0 10 $Q/rows_${k}n${h}.npz $N >> $L 2>&1; T="$T $Q/rows_${k}n${h}.npz*2"
    fi
  done
  $P collect $7 $8 0.0 10 $Q/rows_${k}.npz $N >> $L 2>&1
  R="$R $Q/rows_${k}.npz"
  $P tune $Q/net_${k}.pt $N $R $T seed=$9 >> $L 2>&1
}
case $REP in
  b) round b8 $D/net_a7.pt 1000 10000:15000 1001 10000:15000 1005 10000:10080 1
     round b9 $Q/net_b8.pt 1000 15000:20000 1001 15000:20000 1004 10000:10080 1
     round b10 $Q/net_b9.pt 1002 10000:15000 1003 10000:15000 1005 10080:10160 1 ;;
  c) round c8 $D/net_a7.pt 1002 20000:25000 1003 20000:25000 1005 10160:10240 2
     round c9 $Q/net_c8.pt 1004 20000:25000 1005 20000:25000 1004 10080:10160 2
     round c10 $Q/net_c9.pt 1000 20000:25000 1001 20000:25000 1005 10240:10320 2 ;;
  *) echo "usage: distil_replicate.sh b|c" >&2; exit 2 ;;
esac
N3="$Q/net_${REP}8.pt+$Q/net_${REP}9.pt+$Q/net_${REP}10.pt"
.venv/bin/python docs/experiments/distil_ce.py export $N3 $Q/student_$REP.npz >> $L 2>&1
for s in "10000 --runs 8000" "0 --runs 10000"; do
  .venv/bin/fipwc mc -c ce_student controller.path=$Q/student_$REP.npz controller.label=ce_student_$REP --seed $s \
    disturbance=paper --out outputs/rep --no-progress >> $L 2>&1
done
