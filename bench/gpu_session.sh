#!/usr/bin/env bash
# The GPU benchmark session (device machine): the benchmarks the open issues need from a card. Writes under $OUT.
# Usage there: bash bench/gpu_session.sh <dir of YCB .stl files> [what...]
#   what: queries profile mesh validate plan held gendex fk energy (default: the first seven, in that order)
# Newton's ModelBuilder.finalize runs a Warp kernel on the CPU, so warp's CPU backend (warp/bin/warp-clang.so) must
# be installed beside the CUDA one; a wheel install has it, a pack that leaves it out fails in the shake test.
# SVH=<path of robosuite-models' schunk_svh_right_hand.xml> for "mesh" where robosuite-models is not installed.
set -u
OBJ=${1:-.gpu}
shift || true
WHAT=${*:-queries profile mesh validate plan held gendex}
export PYTHONUNBUFFERED=1 WARPGRASP_YCB_DIR="$OBJ"
UNTUNED="010_potted_meat_can 014_lemon 006_mustard_bottle 077_rubiks_cube"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
run() { echo "== $*"; timeout "${T:-300}" "$@" 2>&1 | grep -v "^Module \|took .* ms\|^   \|^Warp 1\|linesearch" | tail -40
        cp bench/results/*.json "$OUT/" 2>/dev/null; }
for w in $WHAT; do
  case $w in
    queries) T=60 run python bench/queries.py --device cuda:0 --count 4194304 ;;  # the card's BVH query limit
    profile) T=240 run python bench/sim_profile.py --device cuda:0 --hand allegro --object 025_mug --grasps 128 \
               --worlds 1024 8192 --steps 100 --variants protocol "8 parts" "noslip off" ;;  # what limits mujoco_warp
    mesh) T=200 run python bench/mesh_hands.py --device cuda:0 ${SVH:+--hands "$SVH"} --batch 8192 --rounds 1 \
            --variants "mesh, grids" boxes --out mesh-hands-gpu ;;
    validate) T=420 run python bench/validate.py --device cuda:0 --hands allegro shadow --objects $UNTUNED \
                --grasps 256 --plan-batch 4096 --population valid --protocols dexgraspbench gendexgrasp \
                --out validate-untuned-throughput ;;
    plan) T=120 run python bench/plan.py --device cuda:0 --hand barrett --batch 8192 --field on --name plan-barrett-gpu
          T=120 run python bench/plan.py --device cuda:0 --hand shadow --batch 8192 --field on --name plan-shadow-gpu ;;
    held) for h in barrett allegro shadow; do  # plan_held: valid = held in the strict shake test (the dataset's rate)
            # a warm-up and a timed call at 2,048 grasps: at Shadow's 42-47 strict grasps/s on an H200
            # (validate-agreement-cuda0-2026-12-16.json) its two shake tests alone take ~100 s
            T=240 run python bench/held_throughput.py --device cuda:0 --hand $h --batch 2048 --repeat 1 \
              --name held-throughput-$h-gpu
          done ;;
    gendex) T=300 run python bench/gendex_eval.py --device cuda:0 --objects all --k 16 --starts 32 --steps 300 \
              --baseline-num 16 --sim-backend mujoco_cpu ;;  # issue 18's table: the 5 held-out objects, 4 hands
    fk) run python bench/fk.py --device cuda:0 --hand shadow --batch 4096 65536 ;;
    energy) T=80 run python bench/energy.py --device cuda:0 --hands barrett shadow --batch 1024 8192 65536 ;;
    *) echo "unknown part: $w" ;;
  esac
done
cp bench/results/*.json "$OUT/" 2>/dev/null
