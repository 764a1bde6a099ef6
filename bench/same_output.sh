#!/usr/bin/env bash
# Do two builds give the same output? The quickstart's local flow (dataset, a small reverse model,
# synthesis at the defaults and with every synthesis option changed) run with the `rtdiff` of
# build A and of build B, then compared: every HDF5 dataset and attribute (h5py), the weights'
# bytes, the manifest without its wall-clock time. For "behaviour unchanged" checks of a
# refactor: A is the old binary, B the new. HDF5 files are compared by content, not bytes (HDF5
# stamps objects with their write time).
#
#   bash bench/same_output.sh A_RTDIFF B_RTDIFF [OUT=out/same_output]
#
# Prints one line per file and "same output: yes" (exit 0) or "same output: NO" (exit 1).
set -euo pipefail
a="${1:?the rtdiff binary of build A}" b="${2:?the rtdiff binary of build B}" out="${3:-out/same_output}"
for bin in "$a" "$b"; do [ -x "$bin" ] || { echo "same_output: no $bin" >&2; exit 2; }; done
for side in A B; do
  r="$a"; [ "$side" = B ] && r="$b"
  o="$out/$side"
  rm -rf "$o"; mkdir -p "$o"
  "$r" dataset generate --env maze2d-umaze --steps 100000 --seed 0 --action-noise 0.5 \
    --out "$o/data.hdf5" > /dev/null
  "$r" train --data "$o/data.hdf5" --out "$o/model" --direction reverse --horizon 32 --width 256 \
    --depth 3 --steps 1500 --seed 0 --threads 1 > /dev/null
  "$r" synthesize --model "$o/model" --num-transitions 5000 --seed 1 --steps 32 --threads 1 \
    --out "$o/aug.hdf5" > /dev/null
  "$r" synthesize --model "$o/model" --num-transitions 3000 --seed 2 --steps 16 --dis-m 1.2 \
    --no-noise-control --states-per-job 8 --noises-per-state 4 --rewards env --threads 1 \
    --out "$o/aug_options.hdf5" > /dev/null
  "$r" synthesize --model "$o/model" --num-transitions 3000 --seed 3 --steps 8 --no-ood \
    --threads 1 --out "$o/aug_no_ood.hdf5" > /dev/null
done
/usr/bin/python3 - "$out" <<'PY'
import json, sys
import h5py
import numpy as np

out = sys.argv[1]
same = True

def contents(path):
    items = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            items["attrs:" + name] = {k: str(v) for k, v in obj.attrs.items()}
            if isinstance(obj, h5py.Dataset):
                items[name] = obj[()]
        items["attrs:/"] = {k: str(v) for k, v in f.attrs.items()}
        f.visititems(visit)
    return items

for name in ("data.hdf5", "aug.hdf5", "aug_options.hdf5", "aug_no_ood.hdf5"):
    ca, cb = contents(f"{out}/A/{name}"), contents(f"{out}/B/{name}")
    equal = ca.keys() == cb.keys() and all(
        np.array_equal(ca[k], cb[k]) if isinstance(ca[k], np.ndarray) else ca[k] == cb[k]
        for k in ca)
    same &= equal
    print(f"{name}: {len(ca)} datasets and attribute sets, {'identical' if equal else 'DIFFERENT'}")

weights = [open(f"{out}/{s}/model/weights.pt", "rb").read() for s in "AB"]
same &= weights[0] == weights[1]
print(f"model/weights.pt: {'identical' if weights[0] == weights[1] else 'DIFFERENT'} bytes")

def manifest(side):
    m = json.load(open(f"{out}/{side}/model/manifest.json"))
    m.get("training", {}).pop("seconds", None)
    return m

equal = manifest("A") == manifest("B")
same &= equal
print(f"model/manifest.json: {'identical' if equal else 'DIFFERENT'} (wall-clock seconds aside)")
print("same output:", "yes" if same else "NO")
sys.exit(0 if same else 1)
PY
