#!/usr/bin/env bash
# The box drop of ../shared/peers (0.5 m elastic box, E = 1e5 Pa, ν = 0.4, dropped 0.3 m,
# 1/60 s frames) by the full-space FEM/MPM peers and by physskin, one after the other on
# this machine, into runs/benchmarks/report.md (machine, versions, medians, min/max, ratios).
#
#   bash crates/cli/benches/side_by_side.sh [--python PY] [--peers DIR] [--frames N]
#                                          [--out DIR] [--only LIST] [--with-slow]
#                                          [--reuse-peers]
#
#   --python     the peers' Python (a venv with warp-lang, taichi, pbatoolkit, newton; the
#                commands are in DIR/README.md). Without it: $PEERS_PYTHON, else the venv
#                runs/benchmarks/venv, created with exactly those pins when missing
#                (needs PyPI; about 1 GB).
#   --peers      the peer scripts (default ../shared/peers from the repository root).
#   --frames     timed frames per run (default 30; the peers' 100k runs time a third).
#   --only       comma list of peers: warp,taichi_fem,taichi_mpm,pbat,newton_vbd (default all).
#   --with-slow  also Newton's SolverSemiImplicit at 10k (about 50 s a frame on 2 cores).
#   --reuse-peers  keep the RESULT lines of an earlier run's DIR/peers.log and time only
#                physskin again (the peers take ~10 minutes and do not change).
#
# Takes about 10 minutes on the 2-core machine with every peer (Newton's VBD is most of it).
set -euo pipefail

root="$(cd "$(dirname "$0")/../../.." && pwd)"
cd "$root"
python="${PEERS_PYTHON:-}"
peers="$root/../shared/peers"
frames=30
out="runs/benchmarks"
only="warp,taichi_fem,taichi_mpm,pbat,newton_vbd"
slow=0
reuse=0
while [ $# -gt 0 ]; do
  case "$1" in
    --python) python="$2"; shift 2 ;;
    --peers) peers="$2"; shift 2 ;;
    --frames) frames="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --only) only="$2"; shift 2 ;;
    --with-slow) slow=1; shift ;;
    --reuse-peers) reuse=1; shift ;;
    -h|--help) sed -n '2,/^set -euo/p' "$0" | grep '^#' | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "side_by_side.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
  esac
done
case "$frames" in ''|*[!0-9]*) echo "--frames must be a positive integer, not '$frames'" >&2; exit 2 ;; esac
[ "$frames" -ge 1 ] || { echo "--frames must be at least 1" >&2; exit 2; }
if [ "$reuse" = 0 ] && [ ! -f "$peers/common.py" ]; then
  echo "no peer scripts in $peers (expected common.py there); pass --peers DIR" >&2
  exit 2
fi
mkdir -p "$out"
log="$out/peers.log"
if [ "$reuse" = 1 ]; then
  grep -q '^RESULT ' "$log" 2>/dev/null || { echo "--reuse-peers: no RESULT lines in $log yet" >&2; exit 2; }
  echo "reusing the peers' results in $log"
else
  : > "$log"
fi

if [ "$reuse" = 1 ]; then
  python="${python:-python3}"
elif [ -z "$python" ]; then
  python="$out/venv/bin/python"
  if [ ! -x "$python" ]; then
    echo "creating $out/venv with the peers' pinned packages (../shared/peers/README.md)"
    python3 -m venv "$out/venv"
    "$python" -m pip install -q --upgrade pip
    "$python" -m pip install -q warp-lang==1.19.0 taichi==1.7.4 numpy==2.4.6 scipy trimesh
    "$python" -m pip install -q newton==1.8.0 pbatoolkit==0.0.11
  fi
fi
# The peers run from their own folder: a relative interpreter path (the default venv, or
# --python venv/bin/python) is made absolute first, keeping the venv's own symlink.
case "$python" in */*) python="$(realpath -s "$python")" ;; esac
if [ "$reuse" = 0 ]; then
  "$python" -c "import numpy" 2>/dev/null || { echo "$python cannot import numpy: not the peers' venv?" >&2; exit 2; }
  # The peers' versions, kept beside their log for --reuse-peers.
  { "$python" -c "import platform; print('Python', platform.python_version())"
    "$python" -m pip list 2>/dev/null | grep -iE '^(warp-lang|taichi|newton|pbatoolkit|numpy) ' | tr -s ' ' | sed 's/ / /'
  } > "$out/peers_env.txt"
fi

echo "building physskin (release)"
cargo build --release -q -p physskin-cli
bin="$root/target/release/physskin"
[ -n "${CARGO_TARGET_DIR:-}" ] && bin="$CARGO_TARGET_DIR/release/physskin"

third=$(( frames / 3 > 5 ? frames / 3 : 5 ))
run_peer() { # name script args...
  local name="$1"; shift
  [ "$reuse" = 1 ] && return 0
  case ",$only," in *",$name,"*) ;; *) return 0 ;; esac
  echo "peer $name: $*"
  # A peer that fails (a missing wheel, a crash) is logged and left out of the table.
  if ! (cd "$peers" && "$python" "$@") >> "$log" 2>&1; then
    echo "  $name failed; see $log" | tee -a "$log"
  fi
}
run_peer warp bench_warp_fem.py --sizes 10k 100k --frames "$frames"
run_peer taichi_fem bench_taichi_fem.py --sizes 10k 100k --frames "$frames"
run_peer taichi_mpm bench_taichi_mpm.py --sizes 10k 100k --frames "$(( frames / 2 > 5 ? frames / 2 : 5 ))"
run_peer pbat bench_pbat_vbd.py --sizes 10k 100k --frames "$(( frames / 2 > 5 ? frames / 2 : 5 ))"
run_peer newton_vbd bench_newton.py --solver vbd --sizes 10k 100k --frames "$third"
if [ "$slow" = 1 ]; then
  only="$only,newton_semi"
  run_peer newton_semi bench_newton.py --solver semiimplicit --sizes 10k --frames 2
fi

echo "physskin: bench sim --scene box-drop (10k, 100k and 125k lattice vertices)"
"$bin" bench sim --scene box-drop --steps "$frames" --lattice 22,47,50 --json "$out/physskin_box_drop.json" \
  | tee "$out/physskin_box_drop.md"

"$python" - "$log" "$out/physskin_box_drop.json" "$out/report.md" "$frames" <<'EOF'
import json, os, platform, re, subprocess, sys
log, ours_path, report, frames = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])

def sh(cmd):
    try:
        return subprocess.run(cmd, shell=True, capture_output=True, text=True).stdout.strip()
    except Exception:
        return ""

peers = []
for line in open(log, encoding="utf-8", errors="replace"):
    if not line.startswith("RESULT "):
        continue
    parts = line.split()
    kv = dict(p.split("=", 1) for p in parts[2:] if "=" in p)
    peers.append({
        "name": parts[1], "size": kv.get("size"), "verts": int(kv.get("verts", 0)),
        "substeps": kv.get("substeps"), "frames": kv.get("frames"),
        "median": float(kv["median_ms_per_frame"]), "min": float(kv["min_ms"]),
        "max": float(kv["max_ms"]),
    })
ours = json.load(open(ours_path))
def ours_at(verts_lo, verts_hi, mode):
    rows = [r for r in ours if verts_lo <= r["vertices"] <= verts_hi and r["mode"] == mode]
    return rows[0] if rows else None

cpu = sh("lscpu | sed -n 's/^Model name: *//p'") or platform.processor()
mem = sh("free -g | awk '/Mem:/{print $2}'")
env_path = os.path.join(os.path.dirname(log), "peers_env.txt")
env = [l.strip() for l in open(env_path)] if os.path.exists(env_path) else []
peer_env = ", ".join(l for l in env if l) or "unknown (no peers_env.txt)"
lines = [
    "# Box drop: physskin against full-space FEM/MPM peers, side by side",
    "",
    "Written by `bash crates/cli/benches/side_by_side.sh` (peers first, then physskin, one",
    "after the other on one machine). Scene (`../shared/peers/common.py`): 0.5 m box,",
    "E = 1e5 Pa, ν = 0.4, ρ = 1000 kg/m³, dropped from 0.3 m onto y = 0 with friction; one",
    "frame = 1/60 s; median ms per frame after 2 warm-up frames (min–max in brackets).",
    f"physskin: m = 16 handles (a synthetic skinning field: the solver's cost, not a",
    "training's), 1000 cubature points, gravity + floor, every lattice vertex written into",
    "a buffer each frame, the same vertex counts as the peers' tet meshes.",
    "",
    "## Machine and versions",
    "",
    f"- CPU: {cpu}, {os.cpu_count()} cores, {mem} GiB RAM",
    f"- {sh('rustc --version')}; physskin {sh('git rev-parse --short HEAD')}",
    f"- peers: {peer_env}",
    f"- frames timed: {frames} (the peers' 100k runs and slow solvers fewer, see below)",
    "",
    "## Per-frame cost",
    "",
    "| engine | method | vertices | substeps | frames | median ms (min–max) | physskin fast is × faster | physskin full is × faster |",
    "|---|---|---|---|---|---|---|---|",
]
def fmt(r):
    return f"{r['median']:.1f} ({r['min']:.1f}–{r['max']:.1f})"
for p in peers:
    lo, hi = (9000, 12000) if p["verts"] < 50000 else (90000, 115000)
    f, u = ours_at(lo, hi, "fast"), ours_at(lo, hi, "full")
    rf = f"{p['median'] / f['median_ms']:.0f}×" if f else "–"
    ru = f"{p['median'] / u['median_ms']:.0f}×" if u else "–"
    lines.append(f"| {p['name']} | peer | {p['verts']:,} | {p['substeps']} | {p['frames']} | {fmt(p)} | {rf} | {ru} |")
for r in ours:
    lines.append(
        f"| physskin | subspace, {r['mode']} Newton | {r['vertices']:,} | 1 | {r['frames']} | "
        f"{r['median_ms']:.2f} ({r['min_ms']:.2f}–{r['max_ms']:.2f}) | | |")
lines += ["", "## Growth with the mesh", ""]
for mode in ["fast", "full"]:
    a, b = ours_at(9000, 12000, mode), ours_at(120000, 135000, mode)
    if a and b:
        lines.append(f"- {mode} Newton: {b['median_ms']:.2f} ms at {b['vertices']:,} vertices ÷ "
                     f"{a['median_ms']:.2f} ms at {a['vertices']:,} = **{b['median_ms'] / a['median_ms']:.2f}**")
lines += ["", "## physskin phases (median ms per frame)", "",
          "| vertices | mode | assemble | solve | line search | skinning | Newton it |",
          "|---|---|---|---|---|---|---|"]
for r in ours:
    lines.append(f"| {r['vertices']:,} | {r['mode']} | {r['assemble_ms']:.2f} | {r['solve_ms']:.2f} | "
                 f"{r['line_search_ms']:.2f} | {r['skinning_ms']:.2f} | {r['newton_iterations']:.1f} |")
failed = [l.strip() for l in open(log, encoding="utf-8", errors="replace") if "failed; see" in l]
if failed:
    lines += ["", "Peers that did not run: " + "; ".join(failed)]
open(report, "w").write("\n".join(lines) + "\n")
print(f"wrote {report}")
EOF
