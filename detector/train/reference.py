#!/usr/bin/python3
"""Independent references that tests/test_detector.cpp checks the C++ inference against.

  random-model --out M.onnx --classes K --width W --seed S [--image IMG.png --torch-out OUT.json]
      A seeded random-initialised model (BatchNorm statistics randomised so that folding them is
      exercised) exported like train.py does, with its configuration M.json; with --image, torch's
      outputs on that 8-bit RGB image at scale 1 (no resizing) as JSON {"class_prob": [...],
      "aspect_prob": [...], "shape_class": [..], "shape_aspect": [..]}.
  probe-model --out M.onnx [--size 224]
      A fixed network whose "class 1" probability at a cell is the mean red value / 255 over the
      cell's window (a size x size average pool with stride 32) and whose aspect output is one-hot
      on bin 3: it makes the receptive field and stride visible to a geometry test.
  decode --pyramid P.json --config M.json --out BOXES.json [--top-k N]
      The box decoding of detector/include/sand/detector/geometry.hpp written again with numpy,
      from the network outputs the C++ dumped (P.json: image size and per level sx, sy, rows, cols,
      class_prob, aspect_prob).
"""
import argparse
import json
import os
import sys

import numpy as np


def cmd_random_model(a):
    import torch
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from model import SandFCN, export_onnx
    torch.manual_seed(a.seed)
    m = SandFCN(a.classes, width=a.width, input_size=a.size).eval()
    g = torch.Generator().manual_seed(a.seed)
    for mod in m.modules():
        if isinstance(mod, torch.nn.BatchNorm2d):
            n = mod.num_features
            mod.running_mean.copy_(torch.rand(n, generator=g) - 0.5)
            mod.running_var.copy_(0.5 + 1.5 * torch.rand(n, generator=g))
            mod.weight.data.copy_(0.5 + torch.rand(n, generator=g))
            mod.bias.data.copy_(0.4 * torch.rand(n, generator=g) - 0.2)
    export_onnx(m, a.out)
    write_config(a.out, a.classes, a.size, a.width)
    if a.image:
        from torchvision.io import read_image, ImageReadMode
        x = read_image(a.image, ImageReadMode.RGB).float().unsqueeze(0)
        with torch.no_grad():
            c, s = m(x)
        with open(a.torch_out, "w") as f:
            json.dump({"shape_class": list(c.shape), "shape_aspect": list(s.shape),
                       "class_prob": c.flatten().tolist(), "aspect_prob": s.flatten().tolist()}, f)


def write_config(onnx, classes, size, width):
    cfg = {"input_size": size, "width": width, "stride": 32,
           "classes": [{"index": k + 1, "obj_id": 100 + k, "name": f"class{k + 1}"} for k in range(classes)],
           "aspect_log2_centres": [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5], "box_fill": 0.7}
    with open(onnx[:-len(".onnx")] + ".json", "w") as f:
        json.dump(cfg, f, indent=1)


def cmd_probe_model(a):
    import torch
    import torch.nn as nn

    class Probe(nn.Module):
        def __init__(self, size):
            super().__init__()
            self.pool = nn.AvgPool2d(size, stride=32)
            # Aspect output 1 on bin 3, 0 elsewhere, at every cell (a 1x1 conv with zero weights;
            # cv::dnn 4.6 cannot import the Shape op that ones_like would export).
            self.aspect = nn.Conv2d(1, 7, 1)
            self.aspect.weight.data.zero_()
            self.aspect.bias.data.copy_(torch.tensor([0, 0, 0, 1, 0, 0, 0], dtype=torch.float32))

        def forward(self, x):
            m = self.pool(x[:, 0:1]) / 255.0
            cls = torch.cat([1 - m, m], dim=1)
            return cls, self.aspect(m)

    torch.onnx.export(Probe(a.size).eval(), torch.zeros(1, 3, a.size, a.size), a.out, opset_version=11,
                      input_names=["rgb"], output_names=["class_prob", "aspect_prob"],
                      dynamic_axes={"rgb": {2: "h", 3: "w"}, "class_prob": {2: "r", 3: "c"},
                                    "aspect_prob": {2: "r", 3: "c"}})
    write_config(a.out, 1, a.size, 0.0)


def cmd_decode(a):
    with open(a.pyramid) as f:
        p = json.load(f)
    with open(a.config) as f:
        cfg = json.load(f)
    S, fill = cfg["input_size"], cfg["box_fill"]
    centres = np.array(cfg["aspect_log2_centres"])
    W, H = p["image_width"], p["image_height"]
    out = {}
    for ci in cfg["classes"]:
        rows = []
        for li, lv in enumerate(p["levels"]):
            R, C, sx, sy = lv["rows"], lv["cols"], lv["sx"], lv["sy"]
            if R <= 0 or C <= 0:
                continue
            cp = np.array(lv["class_prob"], dtype=np.float64).reshape(-1, R, C)[ci["index"]]
            ap = np.array(lv["aspect_prob"], dtype=np.float32).reshape(-1, R, C)
            best = ap.argmax(axis=0)  # first maximum, as the C++ (strict >)
            r = np.exp2(centres[best])
            long_side = fill * S
            w = np.where(r >= 1, long_side, long_side * r)
            h = np.where(r >= 1, long_side / r, long_side)
            rr, cc = np.meshgrid(np.arange(R), np.arange(C), indexing="ij")
            cx, cy = 32.0 * cc + 0.5 * S, 32.0 * rr + 0.5 * S
            x0 = np.maximum((cx - 0.5 * w) / sx, 0.0)
            x1 = np.minimum((cx + 0.5 * w) / sx, W)
            y0 = np.maximum((cy - 0.5 * h) / sy, 0.0)
            y1 = np.minimum((cy + 0.5 * h) / sy, H)
            for i in range(R):
                for j in range(C):
                    if x0[i, j] < x1[i, j] and y0[i, j] < y1[i, j]:
                        rows.append((-cp[i, j], li, i, j, x0[i, j], y0[i, j], x1[i, j], y1[i, j], cp[i, j]))
        rows.sort(key=lambda t: (t[0], t[1], t[2], t[3]))
        if a.top_k > 0:
            rows = rows[:a.top_k]
        out[str(ci["obj_id"])] = [{"xmin": t[4], "ymin": t[5], "xmax": t[6], "ymax": t[7], "c": t[8]} for t in rows]
    with open(a.out, "w") as f:
        json.dump(out, f)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("random-model")
    r.add_argument("--out", required=True)
    r.add_argument("--classes", type=int, default=3)
    r.add_argument("--width", type=float, default=0.0625)
    r.add_argument("--size", type=int, default=224)
    r.add_argument("--seed", type=int, default=1)
    r.add_argument("--image")
    r.add_argument("--torch-out")
    p = sub.add_parser("probe-model")
    p.add_argument("--out", required=True)
    p.add_argument("--size", type=int, default=224)
    d = sub.add_parser("decode")
    d.add_argument("--pyramid", required=True)
    d.add_argument("--config", required=True)
    d.add_argument("--out", required=True)
    d.add_argument("--top-k", type=int, default=0)
    a = ap.parse_args()
    {"random-model": cmd_random_model, "probe-model": cmd_probe_model, "decode": cmd_decode}[a.cmd](a)


if __name__ == "__main__":
    main()
