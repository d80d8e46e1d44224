# SPDX-License-Identifier: Apache-2.0
# Copyright 2026 the edgestereo_ros maintainers
"""``edgestereo bench``: the harness runs on tiny inputs and writes its reports
(no timing assertions)."""

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from model_fixtures import FULL_SIZE, REFINED, TINY, tiny_model

from edgestereo_ros.data.loaders import motorcycle
from edgestereo_ros.evaluation import (
    ErrorCounts,
    depth_steps,
    disparity_metrics,
    error_counts,
    open_pairs,
    right_occlusion,
    valid_mask,
)
from edgestereo_ros.model import StereoPredictor, build_model, save_weights
from edgestereo_ros.model.predictor import DEFAULT_WEIGHTS
from edgestereo_ros.stereo.backends import BACKENDS, make_predictor
from edgestereo_ros.stereo.fusion import window_photometric_error
from edgestereo_ros.stereo.pipeline import fuse_with_sgbm
from edgestereo_ros.tools.bench.cpu import thread_cpu_seconds
from edgestereo_ros.tools.cli import main

torch.set_num_threads(1)
QUICK = ["--threads", "1", "--warmup", "1", "--repeats", "1", "--matmul-size", "64"]


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory):
    torch.manual_seed(0)
    return save_weights(
        build_model("lite", **TINY), tmp_path_factory.mktemp("bench") / "tiny.safetensors"
    )


@pytest.fixture(scope="module")
def refined_weights(tmp_path_factory):
    torch.manual_seed(0)
    return save_weights(
        build_model("lite", **{**TINY, **REFINED}),
        tmp_path_factory.mktemp("bench") / "refined.safetensors",
    )


def test_predictor_bench_writes_markdown_and_json(tiny_weights, tmp_path, capsys):
    out = tmp_path / "bench"
    args = [
        "bench",
        "--out",
        str(out),
        "--sizes",
        "96x64,80x48",
        "--presets",
        "lite",
        "--backends",
        "eager,trace",
        "--weights",
        str(tiny_weights),
    ]
    assert main(args + QUICK) == 0
    report = json.loads((out / "bench.json").read_text())
    assert {
        "cpu_model",
        "logical_cores",
        "usable_cores",
        "torch_threads",
        "torch",
        "opencv",
    } <= set(report["machine"])
    assert report["machine"]["torch_threads"] == 1
    assert {"size", "gflops_start", "gflops_end", "gflops"} <= set(report["matmul"])
    sgbm = [row for row in report["rows"] if row["method"] == "StereoSGBM_3WAY"]
    nets = [row for row in report["rows"] if row["method"] == "lite"]
    assert [row["size"] for row in sgbm] == [[96, 64], [80, 48]] and all(
        row["num_disparities"] == 16 for row in sgbm
    )
    assert [(row["size"], row["backend"]) for row in nets] == [
        ([96, 64], "eager"),
        ([96, 64], "trace"),
        ([80, 48], "eager"),
        ([80, 48], "trace"),
    ]
    for row in nets:
        assert (
            "error" not in row and not row["random_init"] and row["weights"] == "tiny.safetensors"
        )
        assert {
            "latency_ms",
            "network_ms",
            "first_ms",
            "pairs_per_s",
            "gflop",
            "gflops_per_s",
            "matmul_share",
            "sgbm_ratio",
        } <= set(row)
        assert {"median", "p95", "mean", "min", "n"} <= set(row["latency_ms"]) and row[
            "latency_ms"
        ]["n"] == 1
        assert row["gflop"] > 0
        # the convolutions were found in the profile
        assert 0 < row["conv_gflop"] <= row["gflop"] and row["conv_ms"] > 0
        assert row["conv_gflops_per_s"] == pytest.approx(row["conv_gflop"] / (row["conv_ms"] / 1e3))
    assert nets[0]["inference_size"] == [48, 32]  # lite runs at 0.5 x the input size
    markdown = (out / "bench.md").read_text()
    assert (
        "| size | method | backend |" in markdown
        and "| conv ms | conv GFLOP/s | conv % matmul |" in markdown
        and "StereoSGBM_3WAY (16 disp)" in markdown
    )
    assert "Targets" not in markdown  # only reported at 640x480
    assert "wrote " in capsys.readouterr().out


def test_predictor_bench_takes_a_shipped_file_by_its_name(tmp_path):
    out = tmp_path / "bench"
    args = ["bench", "--out", str(out), "--sizes", "96x64", "--presets", "quarter"]
    assert main(args + ["--backends", "eager", "--weights", "quarter"] + QUICK) == 0
    (row,) = [
        r for r in json.loads((out / "bench.json").read_text())["rows"] if r["method"] == "quarter"
    ]
    assert row["weights"] == "edgestereo_quarter.safetensors" and not row["random_init"], row


def test_presets_without_weights_are_marked_random_init(tmp_path):
    out = tmp_path / "bench"
    assert (
        main(
            [
                "bench",
                "--out",
                str(out),
                "--sizes",
                "64x32",
                "--presets",
                "paper",
                "--backends",
                "eager",
                "--repeats-paper",
                "1",
                "--warmup-paper",
                "0",
            ]
            + QUICK
        )
        == 0
    )
    (row,) = [
        row
        for row in json.loads((out / "bench.json").read_text())["rows"]
        if row["method"] == "paper"
    ]
    assert row["random_init"] and "random init" in row["weights"]
    assert "the timing is valid, the maps are not" in (out / "bench.md").read_text()


def test_bench_argument_errors(tiny_weights, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["bench", "--out", str(tmp_path), "--sizes", "640by480"])
    assert "expected a size WIDTHxHEIGHT" in capsys.readouterr().err
    assert main(["bench", "--out", str(tmp_path), "--backends", "eager,onnx"]) == 2
    assert "unknown --backends onnx" in capsys.readouterr().err
    assert (
        main(
            ["bench", "--out", str(tmp_path), "--weights", str(tiny_weights), "--presets", "paper"]
        )
        == 2
    )
    assert "holds a 'lite' network" in capsys.readouterr().err
    assert main(["bench", "--out", str(tmp_path), "--repeats", "0"]) == 2
    assert "--repeats must be >= 1" in capsys.readouterr().err


# compiling takes minutes
@pytest.mark.parametrize("backend", [name for name in BACKENDS if name != "compile"])
def test_backends_match_eager(backend):
    torch.manual_seed(0)
    model = build_model("lite", **TINY)
    with torch.no_grad():
        for name, module in model.named_modules():
            if name.endswith(".out"):  # zero-initialised output convs would make every disparity 0
                module.weight.normal_(0.0, 0.05)
                module.bias.fill_(0.5)
    rng = np.random.default_rng(0)
    left, right = rng.integers(0, 256, (2, 40, 72, 3), dtype=np.uint8)
    eager = make_predictor("eager", model).predict(left, right)
    other = make_predictor(backend, model).predict(left, right)
    assert np.abs(eager[0]).max() > 0
    np.testing.assert_allclose(other[0], eager[0], atol=1e-3)
    np.testing.assert_allclose(other[1], eager[1], atol=1e-5)


@pytest.mark.parametrize(
    "points, transport, rectify, workers",
    [(None, "raw", False, 1), ("packed", "raw", False, 2), (None, "compressed", True, 2)],
)
def test_e2e_bench_runs_the_node(tiny_weights, tmp_path, points, transport, rectify, workers):
    out = tmp_path / "e2e"
    assert (
        main(
            [
                "bench",
                "--e2e",
                "--out",
                str(out),
                "--weights",
                str(tiny_weights),
                "--threads",
                "1",
                "--e2e-transport",
                transport,
                "--workers",
                str(workers),
                *(["--e2e-rectify"] if rectify else []),
                "--duration",
                "1.5",
                "--e2e-warmup",
                "0.5",
                "--e2e-size",
                "96x64",
                *(["--e2e-points", points] if points else []),
                *(["--e2e-min-confidence", "0.5", "--e2e-sgbm-fusion"] if points else []),
            ]
        )
        == 0
    )
    report = json.loads((out / "e2e.json").read_text())
    # with points, the node thresholds its confidence too (the tiny weights have no head)
    assert report["diagnostics"]["confidence source"] == (
        "spread" if points else "off (publish_confidence false, min_confidence 0)"
    )
    assert ("min_confidence 0.5" in (out / "e2e.md").read_text()) is (points is not None)
    assert ("sgbm_fusion on" in (out / "e2e.md").read_text()) is (points is not None)
    assert ("sgbm_fusion ms mean" in report["diagnostics"]) is (points is not None)
    assert report["config"]["encoding"] == ("rgb8" if transport == "raw" else "jpeg (quality 95)")
    assert ("decode ms mean" in report["diagnostics"]) is (transport == "compressed")
    assert (
        report["config"]["rectify"] is rectify
        and ("rectify ms mean" in report["diagnostics"]) is rectify
    )
    assert report["config"]["points2"] == points and (
        report["points_rate_hz"] > 0 if points else report["points_rate_hz"] is None
    )
    assert ("| points2 rate Hz |" in (out / "e2e.md").read_text()) is (points is not None)
    assert (
        report["config"]["size"] == [96, 64] and report["config"]["weights"] == "tiny.safetensors"
    )
    # as the node reports them
    assert (report["config"]["inference_workers"], report["config"]["threads"]) == (workers, 1)
    assert (
        f"{workers} inference worker{'s' if workers > 1 else ''} of 1 thread;"
        in (out / "e2e.md").read_text()
    )
    assert report["pairs_sent"] > 0 and report["outputs"] > 0
    assert {
        "input_rate_hz",
        "output_rate_hz",
        "latency_ms",
        "dropped_pairs",
        "not_published",
        "node_timing",
        "diagnostics",
    } <= set(report)
    assert {"median", "p95"} <= set(report["latency_ms"])
    # outputs leave in stamp order, whatever the workers
    assert report["output_interval_ms"]["min"] > 0
    assert {"receive_ms_mean", "publish_ms_mean", "inference_ms", "overhead_share"} <= set(
        report["node_timing"]
    )
    cpu = report["cpu_share"]
    assert (
        len(cpu["per inference worker"]) == workers
        and cpu["inference workers"] > 0
        and cpu["executor"] > 0
    )
    assert (
        min(cpu["per inference worker"]) >= 0
        and cpu["inference workers"] + cpu["executor"] + cpu["other node threads"]
        <= os.cpu_count() + 0.05
    )
    markdown = (out / "e2e.md").read_text()
    assert (
        "| output rate Hz |" in markdown
        and "| node overhead / inference |" in markdown
        and "| stamp interval between outputs ms, min / p50 / p95 (cv) |" in markdown
    )
    assert (
        report["config"]["camera_refinement"] is True
        and report["diagnostics"]["camera refinement"] == "not in the weights"
    )


@pytest.mark.parametrize("off", [False, True])
def test_e2e_bench_switches_the_nodes_camera_refinement(refined_weights, tmp_path, off):
    out = tmp_path / "e2e"
    assert (
        main(
            [
                "bench",
                "--e2e",
                "--out",
                str(out),
                "--weights",
                str(refined_weights),
                "--threads",
                "1",
                "--duration",
                "1.5",
                "--e2e-warmup",
                "0.5",
                "--e2e-size",
                "96x64",
                *(["--no-camera-refinement"] if off else []),
            ]
        )
        == 0
    )
    report = json.loads((out / "e2e.json").read_text())
    assert report["outputs"] > 0 and report["config"]["camera_refinement"] is not off
    assert report["diagnostics"]["camera refinement"] == (
        "off (camera_refinement false)" if off else "on"
    )
    assert ("camera refinement off" in (out / "e2e.md").read_text()) is off


def test_ab_weights_script_alternates_the_files_and_reports_ratios(tiny_weights, tmp_path):
    torch.manual_seed(1)
    other = save_weights(
        build_model("lite", **{**TINY, **FULL_SIZE}), tmp_path / "full_size.safetensors"
    )
    script = Path(__file__).resolve().parent.parent / "bench" / "ab_weights.py"
    cmd = [
        sys.executable,
        str(script),
        str(tiny_weights),
        str(other),
        "--size",
        "96x64",
        "--rounds",
        "2",
        "--warmup",
        "1",
        "--threads",
        "1",
        "--confidence",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    rows = [
        [cell.strip() for cell in line.split("|")[1:-1]]
        for line in result.stdout.splitlines()
        if line.startswith("| eager") or line.startswith("| trace")
    ]
    assert [tuple(r[:3]) for r in rows] == [
        (backend, name, flag)
        for backend in ("eager", "trace")
        for name in ("tiny.safetensors", "full_size.safetensors")
        for flag in ("no", "yes")
    ]
    # ratios to the first file, and to the same network without its confidence
    assert [float(r[4]) for r in rows if r[1] == "tiny.safetensors"] == [1.0] * 4
    assert [float(r[6]) for r in rows if r[2] == "no"] == [1.0] * 4
    assert all(float(r[3]) > 0 and float(r[5]) > 0 for r in rows)
    missing = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "none.safetensors")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert missing.returncode == 2 and "none.safetensors" in missing.stderr


def test_sparse_accuracy_script_scores_density_against_the_evaluator():
    script = Path(__file__).resolve().parent.parent / "bench" / "sparse_accuracy.py"
    cmd = [
        sys.executable,
        str(script),
        "--dataset",
        "synthetic",
        "--synthetic-count",
        "2",
        "--spread",
        "1",
        "--spread",
        "3",
        "--threads",
        "1",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = {
        cells[1]: cells[2:]
        for cells in (
            line.strip("|").split(" | ")
            for line in result.stdout.splitlines()
            if line.startswith("| synthetic")
        )
    }
    dense, tight, loose = (
        rows[f"EdgeStereo, {name}"]
        for name in ("dense", "max_disparity_spread 1", "max_disparity_spread 3")
    )
    assert float(dense[0]) == 100.0 and float(tight[0]) < float(loose[0]) < 100.0
    # the marked pixels held the larger errors
    assert float(tight[3].strip(" |")) < float(dense[3].strip(" |"))
    sgbm = rows["StereoSGBM_3WAY, its valid pixels"]
    assert 0 < float(sgbm[0]) < 100.0
    # the confidence rows keep as many pixels as the rows they are set beside
    assert rows["EdgeStereo, most confident at spread 1's density"][0] == tight[0]
    assert rows["EdgeStereo, most confident at SGBM's density"][0] == sgbm[0]
    assert float(rows["EdgeStereo, min_confidence 0.5"][0]) < 100.0

    from edgestereo_ros.evaluation import evaluate_pairs, open_pairs
    from edgestereo_ros.model import StereoPredictor

    torch.set_num_threads(1)
    table = evaluate_pairs(
        StereoPredictor.from_pretrained().predict,
        open_pairs("synthetic", synthetic_count=2),
        sgbm=False,
    )
    assert float(dense[1]) == pytest.approx(table.rows[0].metrics.epe, abs=1e-3)


def test_workers_script_runs_each_configuration_side_by_side_and_sgbm_in_the_same_rounds(
    tiny_weights,
):
    script = Path(__file__).resolve().parent.parent / "bench" / "workers.py"
    cmd = [
        sys.executable,
        str(script),
        "--weights",
        str(tiny_weights),
        "--size",
        "96x64",
        "--configs",
        "1x1,2x1",
        "--rounds",
        "2",
        "--seconds",
        "0.3",
        "--warmup",
        "1",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    rows = [
        [cell.strip() for cell in line.strip("|").split("|")]
        for line in result.stdout.splitlines()
        if line.startswith("| EdgeStereo") or line.startswith("| StereoSGBM")
    ]
    assert [(r[0].split(",")[0], r[1]) for r in rows] == [
        ("EdgeStereo lite", "1x1"),
        ("EdgeStereo lite", "2x1"),
        ("StereoSGBM_3WAY", "1x1"),
        ("StereoSGBM_3WAY", "2x1"),
    ]
    for row in rows:
        per_round = [float(rate) for rate in row[2].split(", ")]
        assert len(per_round) == 2 and all(rate > 0 for rate in per_round) and float(row[5]) > 0
    assert float(rows[0][4]) == float(rows[2][4]) == 1.0
    bad = subprocess.run(
        [sys.executable, str(script), "--configs", "2x0"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode == 2 and "2x0" in bad.stderr


def test_thread_cpu_seconds_reads_each_threads_own_cpu_time():
    ids, used, stop = [], [], threading.Event()

    def spin() -> None:
        ids.append(threading.get_native_id())
        while time.thread_time() < 0.3:  # this thread's own CPU clock, whatever else runs
            pass
        used.append(time.thread_time())
        stop.wait()  # alive until read

    thread = threading.Thread(target=spin)
    before = thread_cpu_seconds(os.getpid())
    thread.start()
    while not used:
        time.sleep(0.01)
    after = thread_cpu_seconds(os.getpid())
    stop.set()
    thread.join()
    assert ids[0] not in before and abs(after[ids[0]] - used[0]) <= 0.05  # clock ticks of 10 ms
    # this thread mostly slept meanwhile
    assert after[threading.get_native_id()] - before[threading.get_native_id()] < 0.2
    assert thread_cpu_seconds(2**22 + 1) == {}  # above the kernel's largest pid: no such process


def test_confidence_pictures_script_draws_six_panels_and_scores_the_kept_pixels(tmp_path):
    script = Path(__file__).resolve().parent.parent / "bench" / "confidence_pictures.py"
    out = tmp_path / "confidence.png"
    cmd = [sys.executable, str(script), "--out", str(out), "--scale", "0.25"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    picture = cv2.imread(str(out))
    # Motorcycle is 741 x 500: three panels across, two down
    assert picture.shape == (250, round(3 * 741 * 0.25), 3)
    kept, sgbm = (
        line for line in result.stdout.splitlines() if line.startswith(("most", "StereoSGBM"))
    )
    # both keep as many pixels
    assert kept.split(",")[0].split(":")[1] == sgbm.split(",")[0].split(":")[1]


def test_upsampling_oracle_script_bounds_the_output_by_its_best_upsampling():
    script = Path(__file__).resolve().parent.parent / "bench" / "upsampling_oracle.py"
    cmd = [sys.executable, str(script), "--dataset", "synthetic", "--count", "2", "--threads", "1"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = {
        cells[1]: [float(v) for part in cells[2:] for v in part.strip(" %|").split(" / ")]
        for cells in (
            line.strip("|").split(" | ")
            for line in result.stdout.splitlines()
            if line.startswith("| synthetic")
        )
    }
    everywhere, near = rows["all"], rows["near steps"]
    # the oracle can only be closer: pixel by pixel it is the truth clipped to the cells' range
    assert everywhere[2] < everywhere[0] and near[2] < near[0]
    # the errors gather at the depth steps
    assert near[0] > everywhere[0]


def test_step_accuracy_script_splits_the_evaluators_error_at_the_depth_steps():
    script = Path(__file__).resolve().parent.parent / "bench" / "step_accuracy.py"
    cmd = [sys.executable, str(script), str(DEFAULT_WEIGHTS), "--dataset", "synthetic"]
    cmd += ["--synthetic-count", "2", "--threads", "1"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = [line.strip("| ").split(" | ") for line in result.stdout.splitlines()]
    network, sgbm = (row for row in rows if row[0] == "synthetic")
    assert sgbm[1] == "StereoSGBM_3WAY" and network[2] == sgbm[2]
    share, near, far = float(network[2]) / 100.0, float(network[3]), float(network[6])
    assert 0.0 < share < 1.0 and near > far  # the steps hold the larger errors
    predictor = StereoPredictor.from_pretrained(DEFAULT_WEIGHTS, backend="eager")
    pooled = ErrorCounts()
    for pair in open_pairs("synthetic", synthetic_count=2):
        pooled += error_counts(predictor.predict(pair["left"], pair["right"])[0], pair["disparity"])
    assert share * near + (1.0 - share) * far == pytest.approx(pooled.summary().epe, abs=2e-3)


def test_step_accuracy_script_scores_the_occluded_pixels_apart():
    script = Path(__file__).resolve().parent.parent / "bench" / "step_accuracy.py"
    cmd = [sys.executable, str(script), str(DEFAULT_WEIGHTS), "--dataset", "synthetic"]
    cmd += ["--synthetic-count", "2", "--threads", "1", "--occluded-apart"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert "| occluded: EPE (px) |" in result.stdout and "| near, visible: EPE" in result.stdout
    rows = [line.strip("| ").split(" | ") for line in result.stdout.splitlines()]
    network, sgbm = (row for row in rows if row[0] == "synthetic")
    assert network[2] == sgbm[2]
    epe = [float(network[i]) for i in (3, 6, 9)]  # occluded, near and visible, elsewhere
    pairs = list(open_pairs("synthetic", synthetic_count=2))
    masks = [(right_occlusion(p["disparity"]), depth_steps(p["disparity"])) for p in pairs]
    hidden = sum(int(h.sum()) for h, _ in masks)
    near = sum(int((n & ~h & valid_mask(p["disparity"])).sum()) for (h, n), p in zip(masks, pairs))
    valid = sum(int(valid_mask(p["disparity"]).sum()) for p in pairs)
    assert float(network[2]) == pytest.approx(100.0 * hidden / valid, abs=0.05)
    predictor = StereoPredictor.from_pretrained(DEFAULT_WEIGHTS, backend="eager")
    pooled = ErrorCounts()
    for pair in pairs:
        pooled += error_counts(predictor.predict(pair["left"], pair["right"])[0], pair["disparity"])
    shares = [hidden / valid, near / valid, 1.0 - (hidden + near) / valid]
    assert sum(s * e for s, e in zip(shares, epe)) == pytest.approx(pooled.summary().epe, abs=3e-3)
    assert epe[0] > epe[2] and epe[1] > epe[2]  # hidden and edge pixels hold the larger errors


def test_fusion_accuracy_script_scores_the_pipelines_fusion():
    script = Path(__file__).resolve().parent.parent / "bench" / "fusion_accuracy.py"
    cmd = [sys.executable, str(script), "--dataset", "synthetic", "--synthetic-count", "2"]
    result = subprocess.run(cmd + ["--threads", "1"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = [line.strip("| ").split(" | ") for line in result.stdout.splitlines()]
    network, every, fused, sgbm = (row for row in rows if row[0] == "synthetic")
    assert [network[1], fused[1], sgbm[1]] == ["network", "+ sgbm_fusion", "StereoSGBM_3WAY"]
    # the support test keeps a subset of the confident pixels; the network alone takes none
    assert float(network[7]) == 0.0 < float(fused[7]) <= float(every[7]) < float(sgbm[7]) == 100
    predictor = StereoPredictor.from_pretrained(DEFAULT_WEIGHTS, backend="eager")
    pooled = ErrorCounts()
    for pair in open_pairs("synthetic", synthetic_count=2):
        left, right = pair["left"], pair["right"]
        disparity = fuse_with_sgbm(predictor, predictor.predict(left, right)[0], left, right)
        pooled += error_counts(disparity, pair["disparity"])
    assert float(fused[2]) == pytest.approx(pooled.summary().epe, abs=1e-3)


def _bench_script(name: str, *args: str) -> subprocess.CompletedProcess:
    """``python bench/NAME ARGS``, its output captured."""
    script = Path(__file__).resolve().parent.parent / "bench" / name
    return subprocess.run(
        [sys.executable, str(script), *args], capture_output=True, text=True, timeout=300
    )


def test_fusion_pictures_script_draws_the_pipelines_fusion(tmp_path):
    out = tmp_path / "fusion.jpg"
    result = _bench_script("fusion_pictures.py", "--example", "motorcycle", "--out", str(out))
    assert result.returncode == 0, result.stderr
    picture = cv2.imread(str(out))
    assert picture.shape == (216, 5 * 320, 3)  # one pair, five panels of 320 px
    sample = motorcycle()
    predictor = StereoPredictor.from_pretrained(DEFAULT_WEIGHTS)
    network = predictor.predict(sample["left"], sample["right"])[0]
    fused = fuse_with_sgbm(predictor, network, sample["left"], sample["right"])
    assert f"{100 * np.mean(fused != network):.1f} % of the pixels from SGBM" in result.stdout
    assert f"EPE {disparity_metrics(fused, sample['disparity']).epe:.3f} px" in result.stdout


def test_disparity_range_script_measures_the_delivered_range_and_the_error_by_disparity():
    script = Path(__file__).resolve().parent.parent / "bench" / "disparity_range.py"
    cmd = [sys.executable, str(script), "--size", "128x96", "--inference-scale", "0.5"]
    cmd += ["--dataset", "synthetic", "--synthetic-count", "2", "--threads", "1"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = [line.strip("| ").split(" | ") for line in result.stdout.splitlines()]
    (shipped,) = (row for row in rows if row[0] == "shipped (scale 0.5)" and len(row) == 7)
    searched, delivered, medians = float(shipped[1]), int(shipped[2]), shipped[3:]
    assert searched == 320 and 16 <= delivered <= 64 and delivered % 16 == 0
    for shift, median in zip((16, 32, 48, 64), map(float, medians)):
        # the cells are the medians furthest from the shift: within 1 px up to the delivered range
        assert abs(median - shift) <= 1.0 + 0.5 or shift > delivered
    counts = next(row for row in rows if row[0] == "n")
    pairs = list(open_pairs("synthetic", synthetic_count=2))
    valid = sum(int(np.sum(np.isfinite(p["disparity"]) & (p["disparity"] > 0))) for p in pairs)
    assert sum(map(int, counts[1:])) == valid
    for method in ("shipped (scale 0.5)", "StereoSGBM_3WAY"):
        (row,) = (r for r in rows if r[0] == method and len(r) == len(counts))
        for cell in row[1:]:
            epe, signed = map(float, cell.split(" / "))
            assert epe >= abs(signed) - 0.01


def test_photometric_pairs_script_scores_each_map_on_real_pairs_without_truth(tmp_path):
    script = Path(__file__).resolve().parent.parent / "bench" / "photometric_pairs.py"
    sample = motorcycle()
    small = {k: cv2.resize(sample[k], (320, 216)) for k in ("left", "right")}
    for name, image in small.items():
        cv2.imwrite(str(tmp_path / f"moto_{name}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    (tmp_path / "lonely_left.png").write_bytes((tmp_path / "moto_left.png").read_bytes())
    shipped = tmp_path / "shipped.safetensors"
    shipped.write_bytes(DEFAULT_WEIGHTS.read_bytes())
    tiny = save_weights(build_model(**TINY), tmp_path / "tiny.safetensors")
    cmd = [sys.executable, str(script), str(shipped), str(tiny), "--dir", str(tmp_path)]
    result = subprocess.run(cmd + ["--threads", "1"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = [line.strip("| ").split(" | ") for line in result.stdout.splitlines()]
    (pair,) = (row for row in rows if row[0] == "moto")  # the left image alone is no pair
    left = cv2.cvtColor(cv2.imread(str(tmp_path / "moto_left.png")), cv2.COLOR_BGR2RGB)
    right = cv2.cvtColor(cv2.imread(str(tmp_path / "moto_right.png")), cv2.COLOR_BGR2RGB)
    disparity = StereoPredictor.from_pretrained(shipped, 1, backend="eager").predict(left, right)[0]
    inside = np.arange(disparity.shape[1])[None, :] - disparity >= 0  # matches in the right view
    error = window_photometric_error(left, right, disparity)[inside].mean()
    assert pair[1] == f"{error:.4f} (1.000)"
    trained, untrained = (float(cell.split()[0]) for cell in pair[1:3])
    assert trained < untrained  # the trained network's map fits the real pair better
    assert rows[-1][:3] == ["pairs below shipped.safetensors", "0 of 1", "0 of 1"]
    assert rows[-1][3] in ("0 of 1", "1 of 1") and len(pair) == 4  # SGBM's column


def test_step_median_pictures_script_draws_the_predictors_median(tmp_path):
    out = tmp_path / "median.jpg"
    result = _bench_script("step_median_pictures.py", "--example", "motorcycle", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert cv2.imread(str(out)).shape == (216, 4 * 320, 3)  # a quarter of the view, 4 panels
    sample = motorcycle()
    predictor = StereoPredictor.from_pretrained(DEFAULT_WEIGHTS)
    on = predictor.predict(sample["left"], sample["right"])[0]
    predictor.applies_step_median = False
    off = predictor.predict(sample["left"], sample["right"])[0]
    assert f"{100 * np.mean(on != off):.1f} % of the pixels changed" in result.stdout
    for label, disparity in (("off", off), ("on", on)):
        epe = disparity_metrics(disparity, sample["disparity"]).epe
        assert f"{label}: EPE {epe:.3f} px" in result.stdout


def test_step_median_pictures_script_refuses_weights_without_one(tmp_path):
    weights = save_weights(tiny_model(), tmp_path / "plain.safetensors")
    out = tmp_path / "o.jpg"
    result = _bench_script("step_median_pictures.py", "--weights", str(weights), "--out", str(out))
    assert result.returncode == 2 and "no step_median in the weights" in result.stderr


def test_weights_pictures_script_draws_each_file_beside_sgbm_and_scores_it(tmp_path):
    out = tmp_path / "weights.jpg"
    result = _bench_script("weights_pictures.py", "default", "quarter", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert cv2.imread(str(out)).shape == (216, 4 * 320, 3)  # left, SGBM and the two files
    sample = motorcycle()
    disparity = StereoPredictor.from_pretrained("quarter").predict(sample["left"], sample["right"])
    m = disparity_metrics(disparity[0], sample["disparity"])
    assert f"quarter {m.epe:.2f} px {m.bad3:.1f} %" in result.stdout
    missing = _bench_script("weights_pictures.py", str(tmp_path / "no.safetensors"), "--out", "o")
    assert missing.returncode == 2 and "no weights file" in missing.stderr
