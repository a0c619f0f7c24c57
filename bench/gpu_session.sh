#!/usr/bin/env bash
# The GPU benchmark session (device machine): FK, BVH query limit, planner, validator. Writes under $OUT.
# Usage there: bash bench/gpu_session.sh <objects dir> [what...]   (what: fk queries plan validate; default all)
set -u
OBJ=${1:-.gpu}
shift || true
WHAT=${*:-fk queries plan energy validate}
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
run() { echo "== $*"; timeout "${T:-300}" "$@" 2>&1 | grep -v "^Module \|took .* ms\|^   \|^Warp 1" | tail -40
        cp bench/results/*.json "$OUT/" 2>/dev/null; }
for w in $WHAT; do
  case $w in
    fk) run python bench/fk.py --device cuda:0 --hand shadow --batch 4096 65536 ;;
    queries) run python bench/queries.py --device cuda:0 ;;
    energy) T=80 run python bench/energy.py --device cuda:0 --hands barrett shadow --batch 1024 8192 65536 ;;
    plan) T=100 run python bench/plan.py --device cuda:0 --hand barrett --object "$OBJ/005_tomato_soup_can.stl" --batch 1024 8192 32768
          T=90 run python bench/plan.py --device cuda:0 --hand shadow --object "$OBJ/005_tomato_soup_can.stl" --batch 1024 8192 ;;
    validate) T=120 run python bench/validate.py --devices cuda:0 --hands parallel_jaw barrett --object can --sizes 256 2048 ;;
  esac
done
cp bench/results/*.json "$OUT/" 2>/dev/null
