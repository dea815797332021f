"""The Python module against the command line: the same configuration, the same frames, the
same estimates (byte for byte but for the times) and the same evaluation. Run by ctest
(tests/CMakeLists.txt) with PYTHONPATH=build/python, SAND_BINARY and lavapipe; every Estimator
and Pipeline here has the Vulkan validation layer on, so a validation error raises."""
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest

import sand

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
YCBV = os.path.join(ROOT, "assets", "ycbv-real")
SAND = os.environ["SAND_BINARY"]
# Small enough for a test: few particles and iterations (the defaults are measured in docs/).
SMALL = {"filter": {"max_iterations": 12, "particles": 48, "proposals": 384}}


def run_sand(*args):
    r = subprocess.run([SAND, *args], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout


def without_times(text):
    def strip(x):
        if isinstance(x, dict):
            return {k: strip(v) for k, v in x.items() if "time" not in k}
        if isinstance(x, list):
            return [strip(v) for v in x]
        return x
    return strip(json.loads(text))


def test_devices_lists_lavapipe_as_chosen():
    devs = sand.devices()
    chosen = [d for d in devs if d["chosen"]]
    assert len(chosen) == 1
    assert chosen[0]["suitable"] and "llvmpipe" in chosen[0]["name"]


def test_config_is_the_command_lines_and_errors_name_fields(tmp_path):
    for weight, search, detector in [("sand", "sand", False), ("paper", "paper", True)]:
        args = ["estimate", "--print-config", "--weight", weight, "--search", search,
                "--boxes", "detector" if detector else "gt"]
        assert sand.config(weight, search, detector) == json.loads(run_sand(*args))
    (tmp_path / "c.json").write_text(json.dumps(SMALL))
    assert sand.config(overrides=SMALL) == json.loads(
        run_sand("estimate", "--print-config", "--boxes", "gt", "--config", str(tmp_path / "c.json")))
    with pytest.raises(sand.Error, match="filter.particles must be at least 1, got 0"):
        sand.Estimator({"filter": {"particles": 0}})
    with pytest.raises(sand.Error, match="nonsense"):
        sand.config(overrides={"filter": {"nonsense": 1}})
    with pytest.raises(sand.Error, match="weight must be"):
        sand.config(weight="depth")


def test_frame_from_numpy_equals_the_dataset_frame_and_bad_arrays_raise():
    f = sand.load_frame(YCBV, 0, 1)
    assert (f.width, f.height) == (640, 480)
    g = sand.Frame(f.depth, f.K, f.rgb)
    assert np.array_equal(g.depth, f.depth) and np.array_equal(g.rgb, f.rgb) and np.array_equal(g.K, f.K)
    assert f.depth.dtype == np.float32 and 0.3 < np.median(f.depth[f.depth > 0]) < 3.0  # metres
    assert sorted(x["obj_id"] for x in f.gt) == [8, 14, 21]
    bad = f.depth.copy()
    bad[100, 200] = np.nan
    with pytest.raises(sand.Error, match=r"depth at pixel \(200, 100\)"):
        sand.Frame(bad, f.K)
    with pytest.raises(sand.Error, match="fx and fy must be > 0"):
        sand.Frame(f.depth, [0.0, 500.0, 320.0, 240.0])
    with pytest.raises(sand.Error, match="colour image"):
        sand.Frame(f.depth, f.K, f.rgb[:100])
    with pytest.raises(sand.Error, match="none.json: cannot open file"):
        sand.load_frame_files("/nonexistent/depth.png", os.path.join(YCBV, "none.json"))
    with pytest.raises(sand.Error, match="missing.png: no such file"):
        sand.load_frame_files("/nonexistent/depth.png", os.path.join(YCBV, "none.json"), pathlib.Path("missing.png"))


def test_estimator_equals_sand_estimate_on_a_real_frame(tmp_path):
    (tmp_path / "c.json").write_text(json.dumps(SMALL))
    run_sand("estimate", "--quiet", "--validation", "--dataset", YCBV, "--frame", "2", "--boxes", "gt",
             "--config", str(tmp_path / "c.json"), "--out-json", str(tmp_path / "cli.json"),
             "--out-csv", str(tmp_path / "cli.csv"))
    est = sand.Estimator(SMALL, validation=True)
    models = sand.ModelLibrary.from_dataset(YCBV)
    frame = sand.load_frame(YCBV, 0, 2)
    seen = []
    r = est.estimate(frame, sand.gt_boxes(YCBV, frame), models, progress=lambda *p: seen.append(p))
    assert without_times(r.to_json(est.config)) == without_times((tmp_path / "cli.json").read_text())
    strip_time = lambda csv: [line.rsplit(",", 1)[0] for line in csv.splitlines()]
    assert strip_time(r.to_csv()) == strip_time((tmp_path / "cli.csv").read_text())
    assert [o.obj_id for o in r.objects] == [8, 14, 21]
    for o in r.objects:
        assert o.T.shape == (4, 4) and np.allclose(o.T[3], [0, 0, 0, 1])
        assert np.allclose(o.T[:3, :3] @ o.T[:3, :3].T, np.eye(3), atol=1e-5)
        assert o.error_m is not None and o.metric in ("ADD", "ADD-S")
    assert seen and seen[0][0] == 1 and seen[-1][0] <= 12
    # Errors keep the library's message.
    with pytest.raises(sand.Error, match="object 99 has no model"):
        est.estimate(frame, {99: np.array([[10, 10, 50, 50, 1.0]])}, models)
    with pytest.raises(sand.Error, match="needs xmin < xmax"):
        est.estimate(frame, {8: np.array([[50, 10, 10, 50]])}, models)


def test_pipeline_equals_sand_estimate_with_detector_boxes_and_evaluate_equals_sand_eval(tmp_path):
    (tmp_path / "c.json").write_text(json.dumps(SMALL))
    run_sand("estimate", "--quiet", "--validation", "--dataset", YCBV, "--frame", "1", "--objects", "8,21",
             "--config", str(tmp_path / "c.json"), "--out-json", str(tmp_path / "cli.json"))
    p = sand.Pipeline(sand.preset_config(detector_boxes=True, overrides=SMALL), validation=True)
    models = sand.ModelLibrary.from_dataset(YCBV)
    frame = sand.load_frame(YCBV, 0, 1)
    r = p.estimate(frame, models, objects=[8, 21])
    (tmp_path / "py.json").write_text(r.to_json(p.config))
    assert without_times((tmp_path / "py.json").read_text()) == without_times((tmp_path / "cli.json").read_text())
    d = p.detect(frame, models, objects=[8, 21])
    assert sorted(d["boxes"]) == [8, 21] and d["boxes"][8].shape[1] == 5
    # Stage 1 alone, as sand detect runs it.
    det = sand.Detector(pathlib.Path(ROOT) / "assets" / "detector" / "sand_fcn.onnx")
    assert det.classes == sand.Detector().classes
    assert 21 in det.classes
    boxes = det.detect(frame, obj_ids=[21], top_k=5)
    assert boxes[21].shape == (5, 5) and np.all(np.diff(boxes[21][:, 4]) <= 0)
    run_sand("eval", "--dataset", YCBV, "--results", str(tmp_path / "cli.json"), "--frames", "results",
             "--out-json", str(tmp_path / "eval.json"))
    cli = json.loads((tmp_path / "eval.json").read_text())
    py = sand.evaluate(YCBV, [str(tmp_path / "py.json")], all_frames=False)
    cli_overall = cli["evaluations"][0]["overall"]
    assert py["overall"]["auc"] == pytest.approx(cli_overall["auc"], abs=1e-9)
    assert py["overall"]["estimated"] == cli_overall["estimated"]
    assert py["overall"]["instances"] == 3
