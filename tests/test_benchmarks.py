"""The benchmark scripts' building blocks (fast; the timings themselves are `make bench`)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("name", sorted(p.stem for p in (REPO / "conf" / "model").glob("*.yaml")))
def test_bench_inference_builds_every_model_config(name):
    # the model configs carry training-only keys (flow_weight, …) the network must not see
    import bench_model

    cfg = yaml.safe_load((REPO / "conf" / "model" / f"{name}.yaml").read_text())
    cfg["image_size"] = [24, 32]
    if "width" in cfg:
        cfg["width"] = 0.125
    res = bench_model.bench_inference(cfg, [24, 32], reps=1)
    assert res["ms_per_pair"] > 0 and res["params_M"] > 0


def test_summary_table_lists_every_benchmark():
    from run_all import summary_table

    merged = {
        "date": "2026-12-13", "machine": "linux, 2 cores",
        "model": {"inference_paper": {"model": "FlowNetSPose(width=1.0)", "image_size": [384, 512], "ms_per_pair": 1500.0},
                  "inference_cpu_preset": {"model": "FlowNetCPose(width=0.25)", "image_size": [96, 128], "ms_per_pair": 9.0},
                  "training_cpu_preset": {"batch": 32, "pairs_per_s": 50.0, "ms_per_step": 640.0},
                  "startup_cpu_preset": {"wall_s": 2.5}},
        "data": {"rows": [{"width_x_height": "128x96", "num_workers": 1, "jitter": True, "pairs_per_s": 200.0},
                          {"width_x_height": "512x384", "num_workers": 0, "jitter": True, "pairs_per_s": 40.0,
                           "path": "old", "decoder": "cv2", "pairs_per_cpu_s": 55.0, "frame_cache": False}]},
        "decode": {"rows": [{"decoder": "pyspng (libspng)", "kind": "color", "ms_median": 4.5, "ms_min": 4.4,
                             "identical": True},
                            {"decoder": "pyspng (libspng)", "kind": "depth", "ms_median": 4.2, "ms_min": 4.1,
                             "identical": False}]},
        "render": {"render": [{"size": "160x120", "ms_per_frame": 6.6}], "first_scene_and_render_s": 12.0},
        "controllers": {"scene": "vssd/house", "tier": "easy", "threads": 1, "ckpt": "shipped",
                        "rows": [{"controller": "cnn", "ms_total": 24.0, "ms_render": 8.0, "ms_estimate": 15.5,
                                  "ms_control": 0.5},
                                 {"controller": "pnp", "ms_total": 70.0, "ms_render": 8.0, "ms_estimate": 61.5,
                                  "ms_control": 0.5}]},
    }
    table = summary_table(merged)
    for text in ("1500.0 ms/pair", "FlowNetCPose(width=0.25) 128x96", "50 pairs/s (640 ms/step)", "2.50 s",
                 "200 pairs/s", "6.6 ms/frame", "12.0 s", "servo cnn (vssd/house, easy, 1 thread(s), ckpt shipped)",
                 "render 8.0 / estimate 15.5", "servo pnp (vssd/house, easy, 1 thread(s)), ms/iteration",
                 "512x384 + depth, old path (cv2), workers 0, jitter True, cold", "55 per CPU-s",
                 "PNG decode 640x480 pyspng (libspng): colour / uint16 depth", "4.50 ms (min 4.40)",
                 "4.20 ms (min 4.10) (NOT identical to cv2)"):
        assert text in table, text
    assert summary_table({"date": "d", "machine": "m"}).count("\n") == 4  # nothing ran: header only


def test_compare_rows_ignores_timings_and_names_what_differs(tmp_path):
    import compare_rows

    header = "key,scene,controller,index,iterations,success,ms_render\n"
    for run, iters, ms in (("a", 12, 5.0), ("b", 12, 7.5), ("c", 13, 5.0)):
        (tmp_path / run / "medium").mkdir(parents=True)
        (tmp_path / run / "medium" / "episodes.csv").write_text(
            header + f"house|0,house,cnn,0,{iters},True,{ms}\nhouse|1,house,cnn,1,9,False,1.0\n")
    assert compare_rows.main([str(tmp_path / "a"), str(tmp_path / "b")]) == 0  # only a timing differs
    diffs = compare_rows.compare(tmp_path / "a", tmp_path / "c")
    assert diffs == ["medium ('cnn', 'house|0'): {'iterations': ('12', '13')}"]
    assert compare_rows.main([str(tmp_path / "a"), str(tmp_path / "nothing")]) == 2


def test_train_step_bench_settings_parse_and_bad_ones_are_refused():
    import bench_train_step

    assert bench_train_step.parse_setting("1x1") == (1, 1, set())
    assert bench_train_step.parse_setting("2x0+cl+bf16") == (2, 0, {"cl", "bf16"})
    for bad in ("2", "ax1", "0x1", "2x1+fast"):
        with pytest.raises(ValueError, match="THREADSxWORKERS"):
            bench_train_step.parse_setting(bad)
    assert bench_train_step.main(["--data", str(Path(__file__).parent), "--settings", "2x1+fast"]) == 2


def test_bench_model_refuses_a_missing_checkpoint_instead_of_skipping_its_rows(tmp_path, capsys):
    import bench_model

    with pytest.raises(SystemExit) as exc:
        bench_model.main(["--ckpt", str(tmp_path / "nope.ckpt"), "--out", str(tmp_path / "m.json")])
    assert exc.value.code == 2 and "no such checkpoint file" in capsys.readouterr().err
    assert not (tmp_path / "m.json").exists()


def test_selection_probes_commands_resume_and_summary_of_real_outputs(tmp_path, capsys):
    # the probes' result files as diagnose.py and stop_rule_study.py really write them: a
    # no-motion estimator's contraction tables and a 3-iteration servo study on the shipped model
    import selection_probes
    import stop_rule_study

    from vs_lightning.servo.contraction import NoMotionEstimator, contraction_diagnostic, write_outputs

    base = tmp_path / "probe" / "run"
    result = contraction_diagnostic(NoMotionEstimator(), scenes=["objects"], views_per_scene=1, camera_width=64,
                                    camera_height=48, progress=False)
    write_outputs(result, base / "diag")
    assert stop_rule_study.main(["--scenes", "1", "--episodes", "1", "--max-iterations", "3",
                                 "--out", str(base / "moved"), "--lighting", "moved"]) == 0
    capsys.readouterr()
    row = selection_probes.summary_row(base)
    assert row["t ratio median / p90, 5–200 mm"].startswith("1.00–1.00 / 1.00 ")  # "no motion" is ratio 1
    assert row["mixed"] == "1.00 / 1.00" and row["spurious at 1°"] == "0.0 mm"
    assert re.fullmatch(r"\d+ / 0 %, \d+\.\d mm", row["moved lamps"])  # 3 iterations: nothing precise
    table = selection_probes.summary_table([base])
    assert table.splitlines()[2].startswith("| run | 1.00–1.00") and "| – |" in table  # probes not run: "–"

    # every stage's command names the checkpoint and its own folder; a finished stage is not rerun
    selection_probes.main(["--ckpt", "shipped", "--name", "run", "--out", str(tmp_path / "probe"), "--dry-run"])
    out = capsys.readouterr().out
    assert "diag: done before" in out and "moved: done before" in out
    commands = [line for line in out.splitlines() if "ckpt" in line and "done before" not in line]
    assert len(commands) == len(selection_probes.STAGES) - 2
    assert all("shipped" in c and str(base) in c for c in commands)
    # --photometric: every probe's estimator with that many refinement steps (the diagnostic on the servo graphs)
    selection_probes.main(["--ckpt", "shipped", "--name", "ph", "--out", str(tmp_path / "probe"), "--dry-run",
                           "--photometric", "0"])
    commands = [line for line in capsys.readouterr().out.splitlines() if "ckpt" in line]
    assert len(commands) == len(selection_probes.STAGES)
    for c in commands:
        assert ("backend=onnx photometric.iterations=0" in c) if "diagnose.py" in c else ("--photometric-iterations 0" in c)
    # --network-every / --within-mm: the loops' tracking settings, not the diagnostic's (no loop there)
    selection_probes.main(["--ckpt", "shipped", "--name", "tr", "--out", str(tmp_path / "probe"), "--dry-run",
                           "--network-every", "3", "--within-mm", "50"])
    commands = [line for line in capsys.readouterr().out.splitlines() if "ckpt" in line]
    for c in commands:
        looped = all(flag in c for flag in ("--network-every 3", "--tracking-within-mm 50 --out"))
        assert looped != ("diagnose.py" in c)
    with pytest.raises(SystemExit, match="no such file"):
        selection_probes.main(["--ckpt", str(tmp_path / "nope.ckpt")])
    with pytest.raises(SystemExit, match="no probe folder"):
        selection_probes.main(["--summary", "nope", "--out", str(tmp_path / "probe")])


def test_bench_controllers_names_set_the_cnn_controllers_tracking():
    import bench_controllers

    assert bench_controllers.make_controller("cnn_every3", "shipped").feature.tracking.network_every == 3
    within = bench_controllers.make_controller("cnn_within50", "shipped")
    assert within.feature.tracking.within_mm == 50.0 and within.backend == "onnx"  # exact: the setting stored
    with pytest.raises(SystemExit, match="cnn_withinN"):
        bench_controllers.make_controller("cnn_within", "shipped")
    # cnn:GROUP.FIELD=VALUE,...: any other setting of the controller
    ctrl = bench_controllers.make_controller("cnn:photometric.max_pixels=3000,keyframe_depth.clip=2.5", "shipped")
    assert ctrl.feature.refiner.max_pixels == 3000 and ctrl.feature.keyframes.clip == 2.5  # exact: the setting 2.5 parsed and stored
    assert ctrl.feature.refines and ctrl.feature.refiner.iterations == 5  # the rest: the defaults
    assert bench_controllers.controller_settings("keyframe_depth.blocks=[2,3],photometric.huber=0.4") == \
        {"keyframe_depth": {"blocks": [2, 3]}, "photometric": {"huber": 0.4}}  # a list keeps its commas
    with pytest.raises(SystemExit, match="GROUP one of photometric"):
        bench_controllers.make_controller("cnn:robot.mass=2", "shipped")
