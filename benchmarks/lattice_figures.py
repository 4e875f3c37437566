"""The paper's Figure 2 panels from models/varela-ca.lqa: frames t = 1, 3, 8, 16 in one montage.

    python benchmarks/lattice_figures.py --out docs/img/varela-ca-frames.png

The seed is the first one (counting from 1) whose catalyst is enclosed by a
ring at t = 16, as in the paper's panel (i), "the first closed boundary";
``--seed`` picks another. Frames are drawn by lqa.drawing.lattice_draw.LatticePainter,
the painter of ``lqa run --snapshot`` for lattice models.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from PIL import Image, ImageDraw

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lqa.drawing.draw import _font, make_painter  # noqa: E402
from lqa.engines import make_engine  # noqa: E402
from lqa.lang.loader import load  # noqa: E402

PANELS = (1, 3, 8, 16)


def frames(model, seed: int) -> tuple[list, bool]:
    sim = make_engine(model, seed=seed)
    out = []
    for t in range(1, PANELS[-1] + 1):
        sim.step()
        if t in PANELS:
            out.append((sim.frame(), sim.counts()))
    return out, bool(sim.observe()["enclosed"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=str(ROOT / "models" / "varela-ca.lqa"))
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--out", default="varela-ca-frames.png")
    ap.add_argument("--pixels", type=int, default=420)
    a = ap.parse_args()
    model = load(a.model)
    seed = a.seed
    if seed is None:
        seed = next(s for s in range(1, 1000) if frames(model, s)[1])
    shots, closed = frames(model, seed)
    painter = make_painter(model, pixels=a.pixels)
    ims = [painter.render(f, c) for f, c in shots]
    w, h = ims[0].size
    label_h = 34
    sheet = Image.new("RGB", (2 * w, 2 * (h + label_h)), (255, 255, 255))
    d = ImageDraw.Draw(sheet)
    font = _font(20)
    for i, (im, t) in enumerate(zip(ims, PANELS)):
        x, y = (i % 2) * w, (i // 2) * (h + label_h)
        d.text((x + w / 2, y + label_h / 2), f"({'abcd'[i]}) t = {t}", font=font, fill=(20, 22, 26), anchor="mm")
        sheet.paste(im, (x, y + label_h))
    sheet = sheet.quantize(colors=128, method=Image.Quantize.MEDIANCUT)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    sheet.save(a.out, optimize=True)
    print(f"{a.out}: seed {seed}, enclosed at t = 16: {closed}")


if __name__ == "__main__":
    main()
