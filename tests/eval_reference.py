#!/usr/bin/python3
"""Independent reference of sand eval's pose errors, for tests/test_eval.cpp.

Usage: eval_reference.py DATASET RESULTS.csv OUT.json

Reads a BOP dataset (models/models_info.json, models_eval/obj_XXXXXX.xyz in metres,
test/<scene>/scene_gt.json) and a BOP results CSV with at most one row per ground-truth instance
(one instance per object and frame), and writes per row {"scene_id", "im_id", "obj_id", "add_m",
"adds_m", "metric", "error_m"} plus the pooled AUC (0-10 cm), accuracy at 2 cm and recall at
0.1 d over every ground-truth instance (missing = failure). ADD: mean |T_est p - T_gt p|; ADD-S:
mean over p of the distance from T_gt p to the nearest T_est q (scipy cKDTree). numpy + scipy
only, nothing shared with the C++ code.
"""
import csv
import json
import os
import sys

import numpy as np
from scipy.spatial import cKDTree


def pose(R, t_mm):
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64).reshape(3, 3)
    T[:3, 3] = np.asarray(t_mm, dtype=np.float64) / 1000.0
    return T


def transform(T, pts):
    return pts @ T[:3, :3].T + T[:3, 3]


def main(dataset, results, out):
    info = json.load(open(os.path.join(dataset, "models", "models_info.json")))
    symmetric = {int(k): bool(v.get("symmetric")) or bool(v.get("symmetries_discrete"))
                 or bool(v.get("symmetries_continuous")) for k, v in info.items()}
    diameter = {int(k): v["diameter"] / 1000.0 for k, v in info.items()}
    points = {}
    gt = {}
    test = os.path.join(dataset, "test")
    for scene in sorted(os.listdir(test)):
        frames = json.load(open(os.path.join(test, scene, "scene_gt.json")))
        for im, entries in frames.items():
            for e in entries:
                key = (int(scene), int(im), int(e["obj_id"]))
                assert key not in gt, "the reference handles one instance per object and frame"
                gt[key] = pose(e["cam_R_m2c"], e["cam_t_m2c"])
    rows = []
    errors = {}
    with open(results) as f:
        for r in csv.DictReader(f):
            key = (int(r["scene_id"]), int(r["im_id"]), int(r["obj_id"]))
            obj = key[2]
            if obj not in points:
                points[obj] = np.loadtxt(os.path.join(dataset, "models_eval", "obj_%06d.xyz" % obj))[:, :3]
            T_est = pose([float(x) for x in r["R"].split()], [float(x) for x in r["t"].split()])
            p_est = transform(T_est, points[obj])
            p_gt = transform(gt[key], points[obj])
            add = float(np.mean(np.linalg.norm(p_est - p_gt, axis=1)))
            adds = float(np.mean(cKDTree(p_est).query(p_gt, k=1)[0]))
            err = adds if symmetric[obj] else add
            errors[key] = err
            rows.append({"scene_id": key[0], "im_id": key[1], "obj_id": obj, "add_m": add, "adds_m": adds,
                         "metric": "ADD-S" if symmetric[obj] else "ADD", "error_m": err})
    n = len(gt)
    e = [errors.get(k) for k in gt]
    summary = {
        "instances": n,
        "auc": sum(max(0.0, 1.0 - x / 0.1) for x in e if x is not None) / n,
        "accuracy_2cm": sum(1 for x in e if x is not None and x < 0.02) / n,
        "recall_01d": sum(1 for k, x in zip(gt, e) if x is not None and x < 0.1 * diameter[k[2]]) / n,
    }
    json.dump({"rows": rows, "summary": summary}, open(out, "w"), indent=1)


if __name__ == "__main__":
    main(*sys.argv[1:4])
