#!/usr/bin/env python3
"""Re-create the curated texture sets under data/textures/ from Debian's packages.

Two disjoint sources, so that the encoder never trains on the ground it is scored on:

* data/textures/train/  SuperTuxKart (package supertuxkart-data): generic textures the
  encoder's VAE trains on (ground, walls, wood, fabric, ...).
* data/textures/sim/    0 A.D. (package 0ad-data): ground textures the simulator paints
  its worlds with, also the held-out set for the encoder's discrimination figures.

SuperTuxKart credits Wildfire Games (0 A.D.) for some artwork, so name filters alone
cannot prove the sets disjoint: every SuperTuxKart candidate is compared with every
0 A.D. candidate (normalised cross-correlation of 32x32 grey thumbnails, in all 8
flips/rotations, and colour-mean distance) and dropped when it looks like one.

Usage:  python3 scripts/make-textures.py [--pkgs DIR]   (needs Pillow and NumPy; output is
byte-identical to the committed sets on a re-run)
The packages are fetched with `apt-get download` into DIR (default /tmp/trav-pkgs) and
unpacked with `dpkg -x`; nothing is installed system-wide.
"""
import argparse
import io
import json
import os
import random
import re
import subprocess
import sys
import zipfile

import numpy as np
from PIL import Image

SIZE = 256
JPEG_QUALITY = 88

STK_EXCLUDE = re.compile(
    r"(_nm|normal|gloss|mask|alpha|icon|gfx|particle|spark|smoke|sky|glow|flare|explode|"
    r"slipstream|skid|shadow|sara_|kiki|cs_tux|konqi|nolok|eyes|caustic|cloud|star|snowflake|"
    r"rain|displace|noise|zipper|item_|water|signs|flag|logo|crowd|character|face|text|"
    r"screen|light|lava|banner|poster|arrow|font|map|terminal|code|beam|fire|bubble|ghost|"
    r"motif|chess|checker|confetti|egypt|ants|pig|monkey|gnu|puerto|guardian|statue)",
    re.I,
)

# 0 A.D. terrain names -> ground class (first match wins).
AD_CLASSES = [
    ("forest_floor", r"forest|forrest"),
    ("mud", r"mud|riparian|peat"),
    ("gravel", r"gravel|pebble|river_rocks|shore_stones|shoreline"),
    ("paving", r"paving|tile|pavement|road|path"),
    ("rock", r"cliff|rocks|rocky|rock_"),
    ("sand", r"sand|dune|beach"),
    ("snow", r"snow|ice|glacial"),
    ("farmland", r"farmland|furrows"),
    ("grass", r"grass|steppe_grass|scrub|shrubs|flora|plants"),
    ("dirt", r"dirt|clay|cracks|fissures|lakebed|wash"),
]
AD_EXCLUDE = re.compile(r"(_norm|_spec|_pers|lava|test|grid|blackness|coral|ocean|underwater|"
                        r"sea_|bridge|corral|blue|brown\.png|gray\.png|green\.png|red\.png|"
                        r"purple|neon|temp\b|_temp|cave)", re.I)


def stk_licences(root):
    """File name -> (copyright, licence) from the Debian copyright file (DEP-5)."""
    text = open(os.path.join(root, "usr/share/doc/supertuxkart-data/copyright")).read()
    table, default = {}, ("SuperTuxKart-Team and contributors", "GPL-3+")
    for para in text.split("\n\n"):
        fields, key = {}, None
        for line in para.split("\n"):
            if line[:1] in (" ", "\t") and key:
                fields[key] += " " + line.strip()
            elif ":" in line:
                key, _, val = line.partition(":")
                fields[key] = val.strip()
        for pattern in fields.get("Files", "").split():
            if pattern.startswith("data/textures/"):
                table[pattern[len("data/textures/"):]] = (
                    fields.get("Copyright", "").strip() or "unnamed contributors",
                    fields.get("License", "").split("\n")[0].strip())
    def lookup(name):
        for pattern, value in table.items():
            if pattern == name or (pattern.endswith("*") and name.startswith(pattern[:-1])):
                return value
        return default
    return lookup


def fetch_packages(pkgs):
    os.makedirs(pkgs, exist_ok=True)
    for name, probe in [("supertuxkart-data", "stk"), ("0ad-data", "0ad")]:
        root = os.path.join(pkgs, probe)
        if os.path.isdir(root):
            continue
        debs = [f for f in os.listdir(pkgs) if f.startswith(name + "_") and f.endswith(".deb")]
        if not debs:
            subprocess.run(["apt-get", "download", name], cwd=pkgs, check=True)
            debs = [f for f in os.listdir(pkgs) if f.startswith(name + "_") and f.endswith(".deb")]
        subprocess.run(["dpkg", "-x", os.path.join(pkgs, debs[0]), root], check=True)


def square(img):
    img = img.convert("RGBA")
    alpha = img.getchannel("A")
    if alpha.getextrema()[0] < 250:
        return None  # cut-outs (leaves, fences) are not surfaces
    img = img.convert("RGB")
    w, h = img.size
    s = min(w, h)
    if s < 128:
        return None
    img = img.crop(((w - s) // 2, (h - s) // 2, (w - s) // 2 + s, (h - s) // 2 + s))
    return img.resize((SIZE, SIZE), Image.LANCZOS)


def thumb(img):
    g = np.asarray(img.convert("L").resize((32, 32), Image.BILINEAR), dtype=np.float64).ravel()
    g = g - g.mean()
    return g / (np.linalg.norm(g) or 1.0)


def variants(img):
    out = []
    for flip in (False, True):
        base = img.transpose(Image.FLIP_LEFT_RIGHT) if flip else img
        for rot in (0, 90, 180, 270):
            out.append(thumb(base.rotate(rot)))
    return out


def mean_rgb(img):
    return np.asarray(img, dtype=np.float64).reshape(-1, 3).mean(axis=0) / 255


def stk_candidates(root):
    tex = os.path.join(root, "usr/share/games/supertuxkart/data/textures")
    for f in sorted(os.listdir(tex)):
        if not f.lower().endswith((".png", ".jpg")) or STK_EXCLUDE.search(f):
            continue
        try:
            img = square(Image.open(os.path.join(tex, f)))
        except Exception:
            continue
        if img is not None:
            yield f, img


def ad_candidates(root):
    z = zipfile.ZipFile(os.path.join(root, "usr/share/games/0ad/mods/public/public.zip"))
    prefix = "art/textures/terrain/types/"
    for info in sorted(z.infolist(), key=lambda i: i.filename):
        name = info.filename
        if not name.startswith(prefix) or not name.endswith(".dds"):
            continue
        rel = name[len(prefix):].replace(".cached.dds", "")
        if AD_EXCLUDE.search(rel):
            continue
        stem = os.path.splitext(rel)[0]
        cls = next((c for c, pat in AD_CLASSES if re.search(pat, stem, re.I)), None)
        if cls is None:
            continue
        try:
            img = square(Image.open(io.BytesIO(z.read(name))))
        except Exception:
            continue
        if img is not None:
            yield stem.replace("/", "__").replace(" ", "_"), cls, img


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--pkgs", default="/tmp/trav-pkgs")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "data", "textures"))
    ap.add_argument("--train-count", type=int, default=120)
    ap.add_argument("--sim-per-class", type=int, default=8)
    args = ap.parse_args()
    fetch_packages(args.pkgs)
    rng = random.Random(7)

    ad = list(ad_candidates(os.path.join(args.pkgs, "0ad")))
    by_class = {}
    for stem, cls, img in ad:
        by_class.setdefault(cls, []).append((stem, img))
    sim = []
    for cls in sorted(by_class):
        items = by_class[cls]
        rng.shuffle(items)
        sim += [(stem, cls, img) for stem, img in items[: args.sim_per_class]]
    ad_names = [stem for stem, _, _ in ad]
    ad_thumbs = np.stack([thumb(img) for _, _, img in ad])
    ad_means = np.stack([mean_rgb(img) for _, _, img in ad])

    train, dropped = [], []
    for f, img in stk_candidates(os.path.join(args.pkgs, "stk")):
        ncc = (np.stack(variants(img)) @ ad_thumbs.T).max(axis=0)
        colour = np.linalg.norm(ad_means - mean_rgb(img), axis=1)
        close = np.flatnonzero((ncc > 0.8) & (colour < 0.1))
        hit = (ad_names[close[0]], round(float(ncc[close[0]]), 3)) if close.size else None
        if hit:
            dropped.append((f, hit))
        else:
            train.append((f, img))
    rng.shuffle(train)
    train = sorted(train[: args.train_count])

    for sub in ("train", "sim"):
        d = os.path.join(args.out, sub)
        os.makedirs(d, exist_ok=True)
        for f in os.listdir(d):
            if f.endswith(".jpg"):
                os.remove(os.path.join(d, f))
    for f, img in train:
        img.save(os.path.join(args.out, "train", os.path.splitext(f)[0] + ".jpg"), quality=JPEG_QUALITY)
    index = []
    for stem, cls, img in sim:
        fname = f"{cls}--{stem}.jpg"
        img.save(os.path.join(args.out, "sim", fname), quality=JPEG_QUALITY)
        index.append({"file": fname, "class": cls, "source": f"art/textures/terrain/types/{stem.replace('__', '/')}"})
    with open(os.path.join(args.out, "sim", "index.json"), "w") as fh:
        json.dump(index, fh, indent=1)
    licence_of = stk_licences(os.path.join(args.pkgs, "stk"))
    with open(os.path.join(args.out, "train", "ATTRIBUTION.md"), "w") as fh:
        fh.write("# Training textures (SuperTuxKart, Debian package supertuxkart-data)\n\n"
                 "Centre-cropped and downscaled to 256x256 by scripts/make-textures.py. "
                 "Each file keeps its upstream licence (from the package's copyright file):\n\n"
                 "| file | copyright | licence |\n|---|---|---|\n")
        for f, _ in train:
            who, lic = licence_of(f)
            fh.write(f"| {os.path.splitext(f)[0]}.jpg (from {f}) | {who} | {lic} |\n")
    with open(os.path.join(args.out, "sim", "ATTRIBUTION.md"), "w") as fh:
        fh.write("# Simulator textures (0 A.D., Debian package 0ad-data)\n\n"
                 "Copyright Wildfire Games and the 0 A.D. artists, licensed CC-BY-SA 3.0 "
                 "(https://creativecommons.org/licenses/by-sa/3.0/). Centre-cropped and "
                 "downscaled to 256x256 by scripts/make-textures.py; `index.json` gives each "
                 "file's source entry in public.zip and its ground class. The encoder never "
                 "trains on these: they are the held-out set of its discrimination figures.\n")
    with open(os.path.join(args.out, "disjointness.json"), "w") as fh:
        json.dump({"train": [f for f, _ in train], "dropped_as_0ad_lookalike": dropped}, fh, indent=1)
    print(f"train: {len(train)} SuperTuxKart textures ({len(dropped)} dropped as 0 A.D. look-alikes)")
    print(f"sim: {len(sim)} 0 A.D. textures in {len(by_class)} classes: "
          + ", ".join(f"{c} {min(len(v), args.sim_per_class)}" for c, v in sorted(by_class.items())))


if __name__ == "__main__":
    sys.exit(main())
