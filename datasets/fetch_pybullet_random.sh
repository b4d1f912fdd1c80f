#!/usr/bin/env bash
# Optional real-mesh corpus (never needed by tests): the ~1000 procedurally generated
# objects that ship in pybullet's data package (pybullet_data/random_urdfs/NNN/NNN.obj).
# Downloads the pybullet==3.2.7 wheel from PyPI with pip (nothing is installed), extracts the
# OBJ files into datasets/pybullet_random/ and writes manifest.tsv (file, family, split).
# Licence: pybullet and pybullet_data are zlib-licensed (see datasets/README.md).
#
#   bash datasets/fetch_pybullet_random.sh
#   physskin data prepare --manifest datasets/pybullet_random/manifest.tsv --out datasets/prepared/pybullet_random
set -euo pipefail
cd "$(dirname "$0")"
out=pybullet_random
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download --no-deps --only-binary=:all: --dest "$tmp" pybullet==3.2.7 \
  || python3 -m pip download --no-deps --no-binary=:all: --dest "$tmp" pybullet==3.2.7
archive=$(ls "$tmp"/pybullet-3.2.7* | head -n 1)
mkdir -p "$out"
python3 - "$archive" "$out" <<'PY'
import sys, zipfile, tarfile, pathlib, zlib
archive, out = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
names = []
def keep(name):
    parts = name.split("/")
    return "random_urdfs" in parts and name.endswith(".obj") and not name.endswith("_coll.obj")
if archive.suffix == ".whl":
    with zipfile.ZipFile(archive) as z:
        for n in z.namelist():
            if keep(n):
                target = out / pathlib.Path(n).name
                target.write_bytes(z.read(n)); names.append(target.name)
else:
    with tarfile.open(archive) as t:
        for m in t.getmembers():
            if m.isfile() and keep(m.name):
                target = out / pathlib.Path(m.name).name
                target.write_bytes(t.extractfile(m).read()); names.append(target.name)
names.sort()
with open(out / "manifest.tsv", "w") as f:
    f.write("file\tfamily\tsplit\n")
    for n in names:
        u = (zlib.crc32(n.encode()) % 1000) / 1000.0  # deterministic 80/10/10 split by name
        split = "train" if u < 0.8 else ("val" if u < 0.9 else "test")
        f.write(f"{n}\tpybullet_random\t{split}\n")
print(f"extracted {len(names)} OBJ files into {out}/ with manifest.tsv")
PY
