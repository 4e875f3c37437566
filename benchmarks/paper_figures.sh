#!/usr/bin/env bash
# Re-make the figures and numbers of docs/paper.md (about a minute on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-runs/paper}
mkdir -p "$out" docs/img
lqa run models/varela.lqa --time 100 --seed 1 --out "$out/p100" --quiet --snapshot "$out/snapshot.png"
lqa plot "$out/p100" --window 20 >/dev/null  # the paper's figure 4 is a 20 s moving average
for f in counts rates phase closure; do cp "$out/p100/$f.png" "docs/img/varela-$f.png"; done
python -c "
from PIL import Image
Image.open('$out/snapshot.png').convert('RGB').quantize(colors=255, method=Image.Quantize.FASTOCTREE).save('docs/img/varela-snapshot.png', optimize=True)"
for s in 1 2 3 4; do lqa run models/varela.lqa --time 300 --seed $s --out "$out/s$s" --quiet & done; wait
lqa plot "$out/s2" >/dev/null && cp "$out/s2/closure.png" docs/img/varela-closure-300s-seed2.png
lqa stats "$out/p100" > "$out/stats-p100.txt"
lqa stats "$out"/s1 "$out"/s2 "$out"/s3 "$out"/s4 > "$out/stats-seeds.txt"
for s in 1 2 3 4; do python -c "
import json; c = json.load(open('$out/s$s/run.json'))['closure']
print('seed $s', c['first_closure'], round(c['enclosed_fraction'], 2), c['mean_repair_time'] and round(c['mean_repair_time'], 1))"; done
