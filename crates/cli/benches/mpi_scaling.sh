#!/usr/bin/env bash
# What data parallelism over MPI buys: the shipped tiny training config (configs/tiny.toml,
# 500 points × 128 transforms a micro-batch) with two micro-batches a step, trained as
# 1 rank × 2 threads and as 2 ranks × 1 thread, pair by pair, on this machine; per setting
# the median step time (min–max over the repetitions), steps/s, the peak memory of a rank,
# the gradient bytes all-reduced per step and per loss, and the all-reduce's time. Then a
# projection to 8 and 64 nodes from the measured compute and a stated network model.
# Writes runs/benchmarks/mpi_scaling.md.
#
#   bash crates/cli/benches/mpi_scaling.sh [--steps N] [--reps R] [--out DIR]
#
# Needs a binary built with `cargo build --release -p physskin-cli --features mpi` and the
# procedural corpus (made here if missing). About 6 minutes on the 2-core machine with the
# defaults (20 steps, 3 repetitions).
set -euo pipefail

root="$(cd "$(dirname "$0")/../../.." && pwd)"
cd "$root"
steps=20
reps=3
out="runs/benchmarks"
while [ $# -gt 0 ]; do
  case "$1" in
    --steps) steps="$2"; shift 2 ;;
    --reps) reps="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    *) echo "unknown flag $1 (see the header of $0)" >&2; exit 2 ;;
  esac
done
bin="${CARGO_TARGET_DIR:-target}/release/physskin"
[ -x "$bin" ] || { echo "no $bin: cargo build --release -p physskin-cli --features mpi" >&2; exit 1; }
[ -x /usr/bin/time ] || { echo "no /usr/bin/time (GNU time, for the peak memory): apt-get install time" >&2; exit 1; }
command -v mpirun > /dev/null || { echo "no mpirun: apt-get install openmpi-bin libopenmpi-dev" >&2; exit 1; }
[ -f datasets/procedural/manifest.tsv ] ||
  "$bin" data procedural --out datasets/procedural --count 200 --seed 0 > /dev/null

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
# configs/tiny.toml with absolute paths, two shapes a step and no checkpoint before the end.
sed -e "s#\.\./datasets/procedural#$root/datasets/procedural#" \
    -e "s#\.\./runs/pretrained/pretrain_tiny#$root/runs/pretrained/pretrain_tiny#" \
    -e "s/^steps = .*/steps = $steps\nshapes_per_step = 2/" \
    -e "s/^time_limit_s = .*/time_limit_s = 0/" \
    -e "s/^checkpoint_every = .*/checkpoint_every = $steps/" \
    -e 's/^name = .*/name = "bench"/' \
    configs/tiny.toml > "$work/bench.toml"

# One run; prints "median_ms max_rss_kb reduce_mb reduce_ms".
run() {
  local mode="$1" log="$work/$1.log"
  rm -rf "$work/bench"
  case "$mode" in
    one) RAYON_NUM_THREADS=2 /usr/bin/time -v "$bin" train --config "$work/bench.toml" --out "$work" > "$log" 2>&1 ;;
    two) /usr/bin/time -v mpirun --allow-run-as-root --oversubscribe -x RAYON_NUM_THREADS=1 -np 2 \
           "$bin" train --config "$work/bench.toml" --out "$work" > "$log" 2>&1 ;;
  esac
  local ms rss mb rms
  ms=$(sed -n 's/^trained [0-9]* steps (\([0-9.]*\) ms\/step median).*/\1/p' "$log")
  rss=$(sed -n 's/.*Maximum resident set size (kbytes): \([0-9]*\)/\1/p' "$log")
  mb=$(sed -n 's/^data parallel over [0-9]* ranks: \([0-9.]*\) MB.*/\1/p' "$log")
  rms=$(sed -n 's/^data parallel .*, \([0-9.]*\) ms\/step median/\1/p' "$log")
  [ -n "$ms" ] || { echo "run $mode failed:" >&2; tail -20 "$log" >&2; exit 1; }
  echo "$ms $rss ${mb:-0} ${rms:-0}"
}

: > "$work/rows"
for r in $(seq 1 "$reps"); do
  # Alternate the order so that drift on a noisy machine hits both alike.
  if [ $((r % 2)) = 1 ]; then order="one two"; else order="two one"; fi
  for mode in $order; do
    row="$(run "$mode")"
    echo "$mode $row" | tee -a "$work/rows"
  done
done

python3 - "$work/rows" "$out/mpi_scaling.md" "$steps" "$reps" <<'EOF'
import statistics, sys, platform, subprocess, datetime
rows, dest, steps, reps = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
data = {"one": [], "two": []}
for line in open(rows):
    mode, ms, rss, mb, rms = line.split()
    data[mode].append((float(ms), int(rss), float(mb), float(rms)))
med = lambda xs: statistics.median(xs)
def col(mode, i): return [r[i] for r in data[mode]]
one_ms, two_ms = med(col("one", 0)), med(col("two", 0))
mb, red_ms = med(col("two", 2)), med(col("two", 3))
losses = 3  # ConFIG over elastic, orthogonality, smoothness: one gradient each per step
cpu = subprocess.run(["sh", "-c", "grep -m1 'model name' /proc/cpuinfo | cut -d: -f2"], capture_output=True, text=True).stdout.strip()
mpi = subprocess.run(["sh", "-c", "mpirun --version | head -1"], capture_output=True, text=True).stdout.strip()
lines = [
    "# Data parallelism over MPI on this machine",
    "",
    f"`bash crates/cli/benches/mpi_scaling.sh --steps {steps} --reps {reps}`, {datetime.date.today()}, "
    f"{cpu}, {subprocess.run(['nproc'], capture_output=True, text=True).stdout.strip()} cores, {mpi}.",
    "configs/tiny.toml (tiny preset, 500 points × 128 transforms per micro-batch, ConFIG over 3 losses) "
    f"with `shapes_per_step = 2`: both settings train the same global batch (that they compute the same steps, bit for bit, is `crates/cli/tests/mpi.rs`'s parity test).",
    "",
    "| setting | step, ms (median, min–max) | steps/s | peak memory per rank | gradient all-reduced per step | all-reduce, ms/step |",
    "|---|---|---|---|---|---|",
    f"| 1 rank × 2 threads | {one_ms:.0f} ({min(col('one',0)):.0f}–{max(col('one',0)):.0f}) | {1e3/one_ms:.2f} | "
    f"{med(col('one',1))/1024:.0f} MiB | — | — |",
    f"| 2 ranks × 1 thread | {two_ms:.0f} ({min(col('two',0)):.0f}–{max(col('two',0)):.0f}) | {1e3/two_ms:.2f} | "
    f"{med(col('two',1))/1024:.0f} MiB | {mb:.2f} MB ({mb/losses:.2f} MB per loss) | {red_ms:.1f} "
    f"({min(col('two',3)):.1f}–{max(col('two',3)):.1f}) |",
    "",
    f"2 ranks × 1 thread over 1 rank × 2 threads: **{one_ms/two_ms:.2f}×** the steps per second. "
    "burn-flex keeps the second core mostly idle within one process (CPU time ≈ 1.2× wall), "
    "so two single-threaded ranks use the machine better; the memory is per rank, so two ranks take twice it.",
    "",
    "## Projection to 8 and 64 nodes",
    "",
    "Assumptions: each node is this machine and runs one rank with both cores and one micro-batch",
    "per step (weak scaling, `shapes_per_step` = nodes), so a node's compute per step is the",
    "measured 1-rank step over its two micro-batches; the all-reduce is a ring over the nodes",
    "(2(N−1)/N × bytes over the link bandwidth, plus 2(N−1) latencies), with the bytes measured",
    "above; no overlap of compute and communication (the loop reduces after the backward).",
    "",
    "| nodes | network | all-reduce, ms/step | step, ms | micro-batches/s | parallel efficiency |",
    "|---|---|---|---|---|---|",
]
compute = one_ms / 2.0
for n in (8, 64):
    for name, bw, lat in (("10 GbE (1.25 GB/s, 50 µs)", 1.25e9, 50e-6), ("100 Gb/s InfiniBand (12.5 GB/s, 2 µs)", 12.5e9, 2e-6)):
        t = (2 * (n - 1) / n * mb * 1e6 / bw + 2 * (n - 1) * lat) * 1e3
        step = compute + t
        lines.append(f"| {n} | {name} | {t:.1f} | {step:.0f} | {n * 1e3 / step:.1f} | {compute / step * 100:.0f} % |")
lines += ["", f"One process, one micro-batch at a time: {1e3/compute:.1f} micro-batches/s."]
open(dest, "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
EOF
