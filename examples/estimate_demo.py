#!/usr/bin/env python3
"""Both stages on the bundled real YCB-Video frame 1 from Python, as tools/demo.sh runs them
with `sand estimate --dataset assets/ycbv-real --scene 0 --frame 1 --boxes detector`.

    PYTHONPATH=build/python python3 examples/estimate_demo.py [--seed N] [--json FILE]

Prints each looked-for object's presence, pose (translation in mm, rotation matrix) and, where
the frame's ground truth has the object, its ADD / ADD-S in mm: the same poses as the command
line's for the same seed (--json writes what `sand estimate --out-json` writes)."""
import argparse
import os
import sys


import sand

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", default=os.path.join(ROOT, "assets", "ycbv-real"))
    ap.add_argument("--scene", type=int, default=0)
    ap.add_argument("--frame", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1, help="random seed of the filter (default 1)")
    ap.add_argument("--json", help="also write the results JSON here (sand estimate --out-json's format)")
    args = ap.parse_args()

    frame = sand.load_frame(args.dataset, args.scene, args.frame)
    models = sand.ModelLibrary.from_dataset(args.dataset)
    config = sand.preset_config(detector_boxes=True, overrides={"filter": {"seed": args.seed}})
    pipeline = sand.Pipeline(config)

    def progress(iteration, max_iterations, active, best_mean):
        if iteration % 25 == 0:
            print(f"  iteration {iteration:4d}/{max_iterations}  active objects {active}", file=sys.stderr)

    result = pipeline.estimate(frame, models, progress=progress)
    print(f"{len(result.objects)} objects looked for, {result.time_s:.1f} s (stages 1 + 2)")
    print(f"{'obj_id':>6} {'name':<22} {'present':<7} {'t (mm)':>26}  {'ADD(-S) mm':>10}  reason")
    for o in result.objects:
        t = o.T[:3, 3] * 1000.0
        err = f"{o.error_m * 1000:.1f}" if o.error_m is not None else "-"
        tt = "  ".join(f"{v:7.1f}" for v in t) if o.iterations else "-"
        print(f"{o.obj_id:>6} {o.name:<22} {'yes' if o.present else 'no':<7} {tt:>26}  {err:>10}  {o.reason}")
        if o.iterations:
            for row in o.T[:3, :3]:
                print(f"{'':>38}R " + " ".join(f"{v:+.4f}" for v in row))
    if args.json:
        with open(args.json, "w") as f:
            f.write(result.to_json(pipeline.config))


if __name__ == "__main__":
    main()
