#!/usr/bin/env bash
# Run on a machine with an NVIDIA GPU: the GPU sim with many envs, GPU rendering, and a short
# batched PSL training run. Each step prints one JSON line of figures.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MS_SKIP_ASSET_DOWNLOAD_PROMPT=1
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
.venv/bin/python scripts/bench_gpu.py --env NutAssembly --num-envs 1024 --render-envs 128
.venv/bin/python -m psl_ms.train env=Lift obs=state num_envs=64 sim_backend=physx_cuda \
  train.episodes=512 train.eval_every=256 train.eval_episodes=4 out_dir=/tmp/psl_gpu_check \
  train.checkpoint_replay=false
