#!/usr/bin/python3
"""Trains the stage-1 network (model.py) on a folder written by `sand make-train-data` and exports
it for `sand detect`: NAME.onnx (softmax inside the graph, opset 11, dynamic height and width)
and NAME.json (the configuration: classes with obj ids, width, input size, aspect bins, box fill,
seed, data, training and validation figures, time).

Run it with Debian's python (/usr/bin/python3: python3-torch, python3-torchvision):

    /usr/bin/python3 detector/train/train.py --data DIR --out /tmp/sand_fcn.onnx [--width 0.125]
        [--epochs 10] [--batch 32] [--lr 0.05] [--val-fraction 0.1] [--seed 1] [--threads 2]

Input (the format of `sand make-train-data`, detector/include/sand/detector/train_data.hpp):
DIR/dataset.json (classes, size, aspect_log2_centres, fill, ...) and DIR/labels.csv with rows
file,class,obj_id,aspect_bin,xmin,ymin,xmax,ymax,visib_fract,fill,source,scene (class 0 = background,
whose aspect_bin -1 is ignored by the aspect loss; scene = the id of the scene a crop was cut from,
-1 for a rendered crop; older folders without the column count as rendered). Images must be size x
size.

Training: SGD with momentum 0.9 and weight decay 5e-4, a one-cycle learning-rate schedule (linear
warm-up over the first 5% of steps, cosine decay), loss = CE(class) + CE(aspect, objects only),
random horizontal shifts of up to 8 px and colour gain as augmentation, a fixed seed for the
split, initialisation and batch order. The held-out split is never trained on: rendered crops are
split stratified by class; crops cut from scenes (make-train-data --scenes) are split by scene, a
seeded val_fraction of the scenes held out whole, because crops of one scene share its objects,
background and lighting, and a per-crop split would put near-copies on both sides (it did: a model
trained that way scored 0.94 on its validation crops and 0.80 on crops of fresh scenes). Its class
accuracy, aspect accuracy (objects only), the chance levels and the scenes on each side are in the
JSON.

Calibration (--calib DIR, a make-train-data folder made with another seed and other photographs):
its images are split in two halves by a seeded permutation; a temperature T of the class softmax
is fitted on the first half (minimum negative log-likelihood, a log-spaced search over 0.25..8
refined to 0.1 %), and the second half measures calibration before and after: the expected
calibration error of the top class (15 equal-width confidence bins, the gap between accuracy and
mean confidence weighted by the bin's share), the same over every class probability (how well
c_k reads as "the window holds class k", what `--min-peak` thresholds), the log-likelihood and the
reliability diagram's bins. T is baked into the exported graph (class_prob = softmax(logits / T))
and everything is recorded in the JSON under "calibration".

Provenance: the JSON records the data folders as given (tools/train_detector.sh runs in its run
folder and gives relative paths), a SHA-256 over the training and calibration folders' files
(sorted relative paths and bytes), the git commit of this file's checkout (with "-dirty" when
tracked files differ), the command line, and --recipe (the script's settings, which
tests/test_detector.cpp compares with the script). Each class records its model's file name and
the SHA-256 of its bytes, so that `sand` can bind classes to a dataset's models by content.
"""
import hashlib
import subprocess
import argparse
import csv
import json
import math
import os
import random
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model import SandFCN, export_onnx  # noqa: E402


def fail(msg):
    print(f"train.py: error: {msg}", file=sys.stderr)
    sys.exit(2)


def read_image(path):
    from torchvision.io import read_image as tv_read, ImageReadMode
    return tv_read(path, ImageReadMode.RGB)  # uint8 3 x H x W, RGB


def load_dataset(folder):
    meta_path = os.path.join(folder, "dataset.json")
    labels_path = os.path.join(folder, "labels.csv")
    for p in (meta_path, labels_path):
        if not os.path.exists(p):
            fail(f"{p}: no such file (is {folder} a folder written by `sand make-train-data`?)")
    with open(meta_path) as f:
        meta = json.load(f)
    size = int(meta["size"])
    K = len(meta["classes"])
    A = len(meta["aspect_log2_centres"])
    rows = []
    with open(labels_path) as f:
        for n, r in enumerate(csv.DictReader(f), start=2):
            cls, abin = int(r["class"]), int(r["aspect_bin"])
            if not 0 <= cls <= K:
                fail(f"{labels_path}:{n}: class {cls} outside 0..{K}")
            if cls > 0 and not 0 <= abin < A:
                fail(f"{labels_path}:{n}: aspect_bin {abin} outside 0..{A - 1} for an object")
            scene = int(r.get("scene") or -1) if r.get("source", "render") == "scene" else -1
            rows.append((r["file"], cls, abin if cls > 0 else -1, scene))
    if not rows:
        fail(f"{labels_path}: no images")
    images = torch.empty(len(rows), 3, size, size, dtype=torch.uint8)
    for i, (file, _, _, _) in enumerate(rows):
        img = read_image(os.path.join(folder, file))
        if img.shape[1:] != (size, size):
            fail(f"{os.path.join(folder, file)}: {img.shape[2]}x{img.shape[1]}, expected {size}x{size}")
        images[i] = img
    cls = torch.tensor([r[1] for r in rows])
    asp = torch.tensor([r[2] for r in rows])
    scenes = [r[3] for r in rows]
    return meta, images, cls, asp, scenes


def split(cls, val_fraction, seed, scenes=None):
    """Rendered crops (scene -1): stratified by class, the first round(val_fraction x n_c) of a
    seeded permutation per class. Scene crops: by scene, the first round(val_fraction x n_scenes)
    of a seeded permutation of the scene ids (at least one when there are two or more) held out
    with all their crops."""
    g = random.Random(seed)

    def held_out(n):  # round(val_fraction x n), at least 1 of 2 or more
        nv = int(round(val_fraction * n))
        return max(1, nv) if val_fraction > 0 and n >= 2 else nv

    labels = cls.tolist()
    scenes = scenes if scenes is not None else [-1] * len(labels)
    train, val = [], []
    for c in sorted(set(labels)):
        idx = [i for i, x in enumerate(labels) if x == c and scenes[i] < 0]
        g.shuffle(idx)
        nv = held_out(len(idx))
        val += idx[:nv]
        train += idx[nv:]
    ids = sorted(set(s for s in scenes if s >= 0))
    g.shuffle(ids)
    held = set(ids[:held_out(len(ids))])
    for i, s in enumerate(scenes):
        if s >= 0:
            (val if s in held else train).append(i)
    return torch.tensor(sorted(train)), torch.tensor(sorted(val))


def augment(x, gen):
    """A random shift of up to 8 px (torch.roll, wrapping around) and a colour gain per image."""
    n = x.shape[0]
    out = torch.empty_like(x)
    shifts = torch.randint(-8, 9, (n, 2), generator=gen)
    for i in range(n):
        dy, dx = int(shifts[i, 0]), int(shifts[i, 1])
        out[i] = torch.roll(x[i], shifts=(dy, dx), dims=(1, 2))
    gain = 1.0 + 0.15 * (torch.rand(n, 3, 1, 1, generator=gen) * 2 - 1)
    return (out * gain).clamp(0, 255)


def evaluate(model, images, cls, asp, batch):
    model.eval()
    correct_c = correct_a = n_a = 0
    conf = None
    with torch.no_grad():
        for s in range(0, len(images), batch):
            x = images[s:s + batch].float()
            lc, la = model.logits(x)
            pc = lc.flatten(1).argmax(1)
            pa = la.flatten(1).argmax(1)
            y, a = cls[s:s + batch], asp[s:s + batch]
            correct_c += int((pc == y).sum())
            m = y > 0
            correct_a += int((pa[m] == a[m]).sum())
            n_a += int(m.sum())
            k = lc.shape[1]
            if conf is None:
                conf = torch.zeros(k, k, dtype=torch.long)
            for t, p in zip(y.tolist(), pc.tolist()):
                conf[t, p] += 1
    return correct_c / max(1, len(images)), correct_a / max(1, n_a), conf


# glibc returns every freed block above 128 KiB to the kernel and maps it again on the next
# allocation; torch's per-step activations are such blocks, and on this 2-core machine that page
# faulting took two thirds of the training time (60 vs 172 images/s measured at 128 px, width
# 0.125). Raising the thresholds keeps the memory in the process. They must be set before the
# process starts, so the script re-executes itself once with them.
MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": "100000000", "MALLOC_TRIM_THRESHOLD_": "1000000000", "MALLOC_ARENA_MAX": "2"}


def reexec_with_malloc_settings():
    if os.environ.get("SAND_TRAIN_REEXEC") == "1" or all(k in os.environ for k in MALLOC_ENV):
        return
    env = dict(os.environ, SAND_TRAIN_REEXEC="1")
    for k, v in MALLOC_ENV.items():
        env.setdefault(k, v)
    os.execve(sys.executable, [sys.executable] + sys.argv, env)


def folder_sha256(folder):
    """SHA-256 over every file under folder: for each in sorted relative-path order, the path,
    a NUL, the bytes."""
    h = hashlib.sha256()
    files = []
    for root, _, names in os.walk(folder):
        files += [os.path.relpath(os.path.join(root, n), folder) for n in names]
    for rel in sorted(files):
        h.update(rel.encode() + b"\0")
        with open(os.path.join(folder, rel), "rb") as f:
            h.update(f.read())
    return h.hexdigest()


def file_sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def git_commit():
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        rev = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, check=True).stdout.strip()
        return rev + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"


def class_logits(model, images, batch=128):
    model.eval()
    out = []
    with torch.no_grad():
        for s in range(0, len(images), batch):
            out.append(model.logits(images[s:s + batch].float())[0].flatten(1))
    return torch.cat(out)


def calibration_figures(logits, y, T, bins=15):
    """ECE of the top class and over all class probabilities, NLL, accuracy and the top-class
    reliability diagram, at temperature T."""
    p = torch.softmax(logits / T, dim=1)
    conf, pred = p.max(1)
    correct = (pred == y).float()
    edges = torch.linspace(0, 1, bins + 1)

    def ece(c, hit):
        total, diagram = 0.0, []
        for b in range(bins):
            m = (c > edges[b]) & (c <= edges[b + 1]) if b else (c >= edges[0]) & (c <= edges[1])
            n = int(m.sum())
            if n:
                acc, mc = float(hit[m].mean()), float(c[m].mean())
                total += n / len(c) * abs(acc - mc)
                diagram.append({"lo": float(edges[b]), "hi": float(edges[b + 1]), "n": n, "accuracy": acc, "confidence": mc})
        return total, diagram

    top, diagram = ece(conf, correct)
    onehot = F.one_hot(y, p.shape[1]).float()
    every, _ = ece(p.flatten(), onehot.flatten())
    nll = float(F.cross_entropy(logits / T, y))
    return {"temperature": T, "ece_top": top, "ece_classwise": every, "nll": nll, "accuracy": float(correct.mean()),
            "reliability": diagram}


def fit_temperature(logits, y):
    nll = lambda T: float(F.cross_entropy(logits / T, y))
    grid = [0.25 * (32 ** (k / 200)) for k in range(201)]  # 0.25 .. 8, log-spaced
    best = min(grid, key=nll)
    lo, hi = best / 1.018, best * 1.018
    while hi / lo > 1.001:  # golden-section refinement
        a, b = lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo)
        if nll(a) < nll(b):
            hi = b
        else:
            lo = a
    return 0.5 * (lo + hi)


def main():
    reexec_with_malloc_settings()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="folder written by `sand make-train-data`")
    ap.add_argument("--out", required=True, help="output NAME.onnx (NAME.json is written beside it)")
    ap.add_argument("--width", type=float, default=0.125, help="width multiplier (1.0 = full VGG-16)")
    ap.add_argument("--epochs", type=int, default=10)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=None, help="peak learning rate (default: 0.05 for sgd, 0.002 for adam)")
    ap.add_argument("--val-fraction", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    ap.add_argument("--max-minutes", type=float, default=0, help="stop training after this long (0 = no limit)")
    ap.add_argument("--no-augment", action="store_true")
    ap.add_argument("--optimizer", choices=["sgd", "adam"], default="sgd",
                    help="sgd: momentum 0.9, Nesterov, weight decay 5e-4; adam: AdamW, weight decay 0.01 (default: sgd)")
    ap.add_argument("--dropout", type=float, default=0.5, help="dropout after fc6 and fc7 (VGG-16: 0.5)")
    ap.add_argument("--calib", default=None,
                    help="held-out make-train-data folder (another seed and other photographs) to fit and "
                         "measure the softmax temperature on; without it the model is left uncalibrated")
    ap.add_argument("--commit", default=None, help="the commit the calling script ran at (default: this checkout's HEAD at the start)")
    ap.add_argument("--recipe", default=None, help="JSON object of the calling script's settings, recorded as is")
    args = ap.parse_args()
    if args.lr is None:
        args.lr = 0.05 if args.optimizer == "sgd" else 0.002
    if not args.out.endswith(".onnx"):
        fail("--out must end in .onnx")
    if not 0 <= args.val_fraction < 1:
        fail("--val-fraction must be in [0, 1)")

    t_start = time.time()
    # At the start (or the caller's, --commit): a commit made while this trains did not make the data.
    commit = args.commit or git_commit()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    random.seed(args.seed)
    np.random.seed(args.seed)
    meta, images, cls, asp, scenes = load_dataset(args.data)
    size, K = int(meta["size"]), len(meta["classes"])
    A = len(meta["aspect_log2_centres"])
    tr, va = split(cls, args.val_fraction, args.seed, scenes)
    scenes_train = sorted(set(scenes[i] for i in tr.tolist() if scenes[i] >= 0))
    scenes_val = sorted(set(scenes[i] for i in va.tolist() if scenes[i] >= 0))
    print(f"data: {len(images)} images {size}x{size}, {K} classes + background; train {len(tr)}, val {len(va)}"
          f" ({time.time() - t_start:.1f} s to load)", flush=True)

    model = SandFCN(K, width=args.width, input_size=size, num_aspect=A, dropout=args.dropout)
    params = sum(p.numel() for p in model.parameters())
    if args.optimizer == "sgd":
        opt = torch.optim.SGD(model.parameters(), lr=args.lr, momentum=0.9, weight_decay=5e-4, nesterov=True)
    else:
        opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=0.01)
    steps_per_epoch = max(1, math.ceil(len(tr) / args.batch))
    total_steps = steps_per_epoch * args.epochs
    warm = max(1, int(0.05 * total_steps))

    def lr_at(step):
        if step < warm:
            return args.lr * (step + 1) / warm
        return 0.5 * args.lr * (1 + math.cos(math.pi * (step - warm) / max(1, total_steps - warm)))

    gen = torch.Generator().manual_seed(args.seed)
    step, history, trained_images = 0, [], 0
    t_train = time.time()
    stopped_early = False
    for epoch in range(args.epochs):
        model.train()
        order = tr[torch.randperm(len(tr), generator=gen)]
        loss_sum = n_sum = 0.0
        t_ep = time.time()
        for s in range(0, len(order), args.batch):
            idx = order[s:s + args.batch]
            x = images[idx].float()
            if not args.no_augment:
                x = augment(x, gen)
            y, a = cls[idx], asp[idx]
            for g in opt.param_groups:
                g["lr"] = lr_at(step)
            lc, la = model.logits(x)
            loss = F.cross_entropy(lc.flatten(1), y)
            m = y > 0
            if m.any():  # the aspect loss is ignored on background images
                loss = loss + F.cross_entropy(la.flatten(1)[m], a[m])
            opt.zero_grad()
            loss.backward()
            opt.step()
            step += 1
            loss_sum += float(loss) * len(idx)
            n_sum += len(idx)
            trained_images += len(idx)
            if args.max_minutes > 0 and time.time() - t_train > 60 * args.max_minutes:
                stopped_early = True
                break
        ep_time = time.time() - t_ep
        vc, vaa, _ = evaluate(model, images[va], cls[va], asp[va], 64) if len(va) else (float("nan"),) * 2 + (None,)
        history.append({"epoch": epoch + 1, "loss": loss_sum / max(1, n_sum), "val_class_acc": vc,
                        "val_aspect_acc": vaa, "seconds": ep_time, "images_per_s": n_sum / max(ep_time, 1e-9)})
        print(f"epoch {epoch + 1}/{args.epochs}  loss {loss_sum / max(1, n_sum):.4f}  val class acc {vc:.3f}  "
              f"val aspect acc {vaa:.3f}  {ep_time:.0f} s  {n_sum / max(ep_time, 1e-9):.1f} img/s", flush=True)
        if stopped_early:
            print(f"stopped after {args.max_minutes} minutes (--max-minutes)", flush=True)
            break
    train_seconds = time.time() - t_train

    vc, vaa, conf = evaluate(model, images[va], cls[va], asp[va], 64) if len(va) else (float("nan"), float("nan"), None)
    counts = torch.bincount(cls[va], minlength=K + 1).tolist() if len(va) else []
    chance_class = max(counts) / max(1, sum(counts)) if counts else float("nan")
    va_obj = asp[va][cls[va] > 0] if len(va) else torch.tensor([], dtype=torch.long)
    chance_aspect = (torch.bincount(va_obj, minlength=A).max().item() / len(va_obj)) if len(va_obj) else float("nan")

    calibration = None
    if args.calib:
        cmeta, cimages, ccls, _, _ = load_dataset(args.calib)
        if [c["obj_id"] for c in cmeta["classes"]] != [c["obj_id"] for c in meta["classes"]]:
            fail(f"{args.calib}: its classes differ from {args.data}'s")
        perm = torch.randperm(len(cimages), generator=torch.Generator().manual_seed(args.seed + 1))
        fit, test = perm[: len(perm) // 2], perm[len(perm) // 2:]
        logits = class_logits(model, cimages)
        T = fit_temperature(logits[fit], ccls[fit])
        before, after = calibration_figures(logits[test], ccls[test], 1.0), calibration_figures(logits[test], ccls[test], T)
        calibration = {"folder": args.calib, "sha256": folder_sha256(args.calib), "images": len(cimages),
                       "fit_images": len(fit), "test_images": len(test), "generator": cmeta,
                       "temperature": T, "before": before, "after": after,
                       "ece": "15 equal-width bins; top = the top class's confidence against its accuracy; "
                              "classwise = every class probability against its class's presence"}
        model.temperature = T
        print(f"calibration on {len(test)} held-out images: temperature {T:.3f}; ECE top {before['ece_top']:.4f} -> "
              f"{after['ece_top']:.4f}, classwise {before['ece_classwise']:.4f} -> {after['ece_classwise']:.4f}; "
              f"NLL {before['nll']:.4f} -> {after['nll']:.4f}", flush=True)
    export_onnx(model, args.out)
    for c in meta["classes"]:
        if not os.path.exists(c.get("model", "")):
            fail(f"{c.get('model')}: the model of class {c['index']} ({c['name']}) is gone; cannot record its SHA-256")
    classes = [{"index": c["index"], "obj_id": c["obj_id"], "name": c["name"], "model": os.path.basename(c["model"]),
                "sha256": file_sha256(c["model"])} for c in meta["classes"]]
    generator = dict(meta, classes=[dict(c, model=os.path.basename(c["model"])) for c in meta["classes"]])
    config = {
        "format": "sand-fcn-1",
        "onnx": os.path.basename(args.out),
        "input": "rgb: 1 x 3 x H x W float32 RGB 0..255 (normalisation inside the graph)",
        "outputs": {"class_prob": "1 x (K+1) x rows x cols, channel 0 = background",
                    "aspect_prob": "1 x A x rows x cols"},
        "input_size": size, "width": args.width, "stride": 32,
        "classes": classes,
        "aspect_log2_centres": meta["aspect_log2_centres"],
        "aspect_decoding": "argmax bin",
        "box_fill": 0.5 * (meta["fill"][0] + meta["fill"][1]),
        "seed": args.seed,
        "data": {"folder": args.data, "sha256": folder_sha256(args.data), "images": len(images), "train": len(tr),
                 "val": len(va), "split": "rendered crops stratified by class, scene crops by whole scene",
                 "scenes_train": scenes_train, "scenes_val": scenes_val, "generator": generator},
        "training": {"epochs_run": len(history), "epochs": args.epochs, "batch": args.batch, "lr": args.lr,
                     "optimizer": args.optimizer, "dropout": args.dropout,
                     "augment": not args.no_augment, "threads": args.threads, "parameters": params,
                     "seconds": train_seconds, "images_trained": trained_images,
                     "images_per_s": trained_images / max(train_seconds, 1e-9), "history": history,
                     "torch": torch.__version__},
        "validation": {"class_acc": vc, "aspect_acc": vaa, "chance_class_acc": chance_class,
                       "chance_aspect_acc": chance_aspect,
                       "confusion": conf.tolist() if conf is not None else None},
        "calibration": calibration,
        "provenance": {"commit": commit, "command": [os.path.basename(sys.argv[0])] + sys.argv[1:],
                       "recipe": json.loads(args.recipe) if args.recipe else None},
        "total_seconds": time.time() - t_start,
    }
    cfg_path = args.out[:-len(".onnx")] + ".json"
    with open(cfg_path, "w") as f:
        json.dump(config, f, indent=1)
    print(f"validation: class acc {vc:.3f} (chance {chance_class:.3f}), aspect acc {vaa:.3f} "
          f"(chance {chance_aspect:.3f}); trained {trained_images} images in {train_seconds:.0f} s "
          f"({trained_images / max(train_seconds, 1e-9):.1f} img/s)")
    print(f"wrote {args.out} and {cfg_path}")


if __name__ == "__main__":
    main()
