#!/usr/bin/env bash
# The paper-size network against the authors' PyTorch release on this machine, one after
# the other in one run: inference at 10k query points and one training step at 1024
# transforms × 1000 points, into runs/benchmarks/release_network.md (machine, versions,
# medians, min–max, ratios) with the raw outputs beside it.
#
#   bash crates/cli/benches/release_network.sh --release DIR --python PY
#        [--peers DIR] [--out DIR] [--runs N] [--steps N]
#
#   --release  a checkout of github.com/zju3dv/PhysSkin at commit 4fe89cc (holds train.py
#              and physskin/); not vendored here, it is the authors' code.
#   --python   a Python with torch 2.x, numpy and conflictfree==0.1.8 (the release's
#              pytorch_lightning is shimmed by the peer script). Default: $RELEASE_PYTHON.
#   --peers    the peer scripts (default ../shared/peers from the repository root):
#              bench_release_train_step.py times the release's own training_step.
#   --runs     timed inference calls on each side (default 5).
#   --steps    timed training steps on each side (default 3, after one warm-up; M-ConFIG
#              rows time 3× as many, one loss each, the losses in turn).
#
# Both sides: 2 threads, random inputs (256 × 768 shape latents, points in [-1, 1]³), the
# release's config of scripts/train_physskin.sh (16 handles, 32 handle tokens, 1
# self-attention layer, MLP 1536 → 512 → 512). The release's step needs about 17 GiB.
# Takes about 10 minutes on the 2-core machine.
set -euo pipefail

root="$(cd "$(dirname "$0")/../../.." && pwd)"
cd "$root"
release=""
python="${RELEASE_PYTHON:-}"
peers="$root/../shared/peers"
out="runs/benchmarks"
runs=5
steps=3
while [ $# -gt 0 ]; do
  case "$1" in
    --release) release="$2"; shift 2 ;;
    --python) python="$2"; shift 2 ;;
    --peers) peers="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    --steps) steps="$2"; shift 2 ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | grep '^#' | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "release_network.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
for pair in "--runs:$runs" "--steps:$steps"; do
  v="${pair#*:}"
  case "$v" in ''|*[!0-9]*|0) echo "${pair%%:*} must be a positive integer, not '$v'" >&2; exit 2 ;; esac
done
[ -n "$release" ] && [ -f "$release/train.py" ] && [ -d "$release/physskin" ] || {
  echo "--release DIR: a checkout of zju3dv/PhysSkin at 4fe89cc (train.py and physskin/), not '$release'" >&2
  exit 2
}
[ -n "$python" ] || { echo "--python PY: a Python with torch, numpy and conflictfree==0.1.8" >&2; exit 2; }
"$python" -c "import torch, conflictfree" 2>/dev/null || {
  echo "$python cannot import torch and conflictfree; pip install torch numpy conflictfree==0.1.8" >&2
  exit 2
}
[ -f "$peers/bench_release_train_step.py" ] || { echo "no bench_release_train_step.py in $peers; pass --peers DIR" >&2; exit 2; }
bin="target/release/physskin"
[ -x "$bin" ] || { echo "build first: cargo build --release -p physskin-cli" >&2; exit 2; }
mkdir -p "$out"

echo "release: inference (10k points) and training step (1024 × 1000) ..."
"$python" "$peers/bench_release_train_step.py" "$release" --transforms 1024 --points 1000 \
  --warmup 1 --steps "$steps" --infer-points 10000 --infer-runs "$runs" --threads 2 \
  > "$out/release_network_release.json"
echo "physskin: bench model and bench train-step ..."
RAYON_NUM_THREADS=2 "$bin" bench model --presets paper,paper:ffn4 --backends flex \
  --points 10000 --runs "$runs" > "$out/release_network_model.md"
# The release's two losses (like for like), then the three `physskin train` takes.
: > "$out/release_network_step.md"
for losses in 2 3; do
  RAYON_NUM_THREADS=2 "$bin" bench train-step --presets paper,paper:ffn4 --backends flex \
    --combine config,m-config --losses "$losses" --transforms 1024 --points 1000 \
    --runs "$((3 * steps))" >> "$out/release_network_step.md"
done

python3 - "$out" "$(git rev-parse --short HEAD)" "$(rustc --version)" <<'PY'
import json, os, platform, re, sys
out, commit, rustc = sys.argv[1:4]
rel = json.load(open(os.path.join(out, "release_network_release.json")))

def rows(path):
    """The Markdown table rows of a bench's output, as lists of cells."""
    table = []
    for line in open(path):
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and not set(line.strip()) <= set("|-") and cells[0] != "preset":
            table.append(cells)
    return table

def ms(cell):
    """'1243.9 (1232.3–1314.8)' → (median, min, max) in ms."""
    v = [float(x.replace(",", "")) for x in re.findall(r"[\d,]+\.?\d*", cell)]
    return v[0], v[1], v[2]

def fmt(t):
    return f"{t[0]:,.0f} ({t[1]:,.0f}–{t[2]:,.0f})"

cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
mem = int(next(l.split()[1] for l in open("/proc/meminfo") if l.startswith("MemTotal"))) / 2**20
inf = rel["infer_forward_s"]
r_inf = (inf["median"] * 1e3, inf["min"] * 1e3, inf["max"] * 1e3)
st = rel["train_step_s"]
r_step = (st["median"] * 1e3, st["min"] * 1e3, st["max"] * 1e3)
lines = [
    "# The paper-size network: physskin against the authors' PyTorch release, side by side",
    "",
    "Written by `bash crates/cli/benches/release_network.sh` (the release first, then physskin,",
    "one after the other on one machine, 2 threads each). Inputs are random on both sides:",
    "256 × 768 shape latents, query points in [-1, 1]³. Median, min–max in brackets.",
    "",
    "## Machine and versions",
    "",
    f"- CPU: {cpu}, {os.cpu_count()} cores, {mem:.0f} GiB RAM",
    f"- {rustc}; physskin {commit}",
    f"- release: zju3dv/PhysSkin 4fe89cc, torch {rel.get('torch')}, conflictfree {rel.get('conflictfree')}, Python {rel.get('python')}",
    f"- release decoder: {rel['params']:,} parameters",
    "",
    "## Inference, 10,000 query points (decoder given the latents)",
    "",
    "| network | folds | ms | release ÷ this |",
    "|---|---|---|---|",
    f"| release (PyTorch, 1× ReLU FFNs) | | {fmt(r_inf)} | 1.00 |",
]
for cells in rows(os.path.join(out, "release_network_model.md")):
    preset, folds = cells[0], cells[4]
    for label, cell in ((f"physskin {preset}", cells[5]), (f"physskin {preset}, layer by layer", cells[6])):
        t = ms(cell)
        lines.append(f"| {label} | {folds if 'layer' not in label else 'none'} | {fmt(t)} | {r_inf[0] / t[0]:.2f} |")
lines += [
    "",
    f"## One training step, 1024 transforms × 1000 points",
    "",
    "| network | step ms | peak memory | release ÷ this |",
    "|---|---|---|---|",
    f"| release (its training_step: ConFIG over 2 losses, Adam) | {fmt(r_step)} | {rel['peak_rss_gib_train']:.1f} GiB (process peak) | 1.00 |",
]
for cells in rows(os.path.join(out, "release_network_step.md")):
    t = ms(cells[3])
    lines.append(f"| physskin {cells[0]} ({cells[2]}) | {fmt(t)} | {cells[5]} | {r_step[0] / t[0]:.2f} |")
lines += [
    "",
    "An M-ConFIG step takes one loss's forward + backward (the losses in turn) and updates the",
    "model once; a ConFIG step takes every loss's. Peak memory: physskin's is the step's own",
    "resident high-water mark above the process before it; the release's is its process peak.",
    "",
    "The release's phases (median s): " + ", ".join(f"{k} {v:.2f}" for k, v in rel["phase_median_s"].items()),
    "",
    "Raw outputs: `release_network_release.json`, `release_network_model.md`, `release_network_step.md`.",
]
path = os.path.join(out, "release_network.md")
open(path, "w").write("\n".join(lines) + "\n")
print(f"wrote {path}")
PY
