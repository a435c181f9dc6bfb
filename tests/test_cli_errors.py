"""One error style for every CLI: bad input → `error: <message>` naming the file or key, exit 2,
no traceback, nothing already written touched; full traceback with VS_LIGHTNING_DEBUG=1.
Also the data checker (`python -m vs_lightning.data.check`) and the depth probe at open."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from fake_seven_scenes import make_tree  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("HYDRA_FULL_ERROR", "VS_LIGHTNING_DEBUG")}
    env["PYTHONPATH"] = str(REPO / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env["OMP_NUM_THREADS"] = "1"
    env.update(extra)
    return env


def _train_cmd(tmp_path, *args) -> list[str]:
    cmd = [sys.executable, str(REPO / "train.py"), "data=sevenscenes", "data.num_workers=0", "data.batch_size=2",
           "data.image_size=[24,32]", "trainer.fast_dev_run=true", "logger=none", f"hydra.run.dir={tmp_path}/run",
           *args]
    if not any(a.startswith("data.scenes=") for a in args):
        cmd.append("data.scenes=all")
    return cmd


def _train(tmp_path, *args, env=None):
    return subprocess.run(_train_cmd(tmp_path, *args), cwd=tmp_path, env=env or _env(), capture_output=True,
                          text=True, timeout=300)


def _assert_one_line(p, *expected):
    assert p.returncode == 2, p.stderr[-3000:]
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("error: "), p.stderr[-3000:]
    for e in expected:
        assert e in last, (e, last)


def _tree(tmp_path, **kw) -> Path:
    root = tmp_path / "7scenes"
    make_tree(root, hw=(24, 32), **kw)
    return root


def _pose(root: Path) -> Path:
    return root / "chess" / "seq-01" / "frame-000001.pose.txt"


BAD_TRAIN_INPUTS = ("beta", "lr", "image_size", "shading", "missing_root", "unknown_scene", "nan_pose",
                    "non_rigid_pose", "depth_8bit", "empty_split", "colour_not_png", "unknown_key")


def _bad_train_case(tmp_path: Path, case: str) -> tuple[list[str], tuple[str, ...]]:
    """A tree broken the way ``case`` says; the train.py arguments and the words the error must name."""
    root = _tree(tmp_path)
    args = [f"data.root={root}"]
    expected: tuple[str, ...] = ()
    if case == "beta":
        args, expected = args + ["loss.beta=-1"], ("loss.beta=-1", "≥ 0")
    elif case == "lr":
        args, expected = args + ["optim.lr=0"], ("optim.lr=0",)
    elif case == "image_size":
        args, expected = args + ["data.image_size=[8,8]"], ("data.image_size",)
    elif case == "shading":
        args, expected = args + ["data.shading_fraction=2"], ("data.shading_fraction=2", "[0, 1]")
    elif case == "missing_root":
        args, expected = [f"data.root={tmp_path}/nowhere"], ("nowhere", "directory not found")
    elif case == "unknown_scene":
        args, expected = args + ["data.scenes=[kitchen]"], ("kitchen",)
    elif case == "nan_pose":
        _pose(root).write_text("1 0 0 nan\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
        expected = ("frame-000001.pose.txt", "NaN")
    elif case == "non_rigid_pose":
        _pose(root).write_text("1.2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
        expected = ("frame-000001.pose.txt", "orthonormal")
    elif case == "depth_8bit":
        for d in (root / "chess" / "seq-01").glob("*.depth.png"):
            cv2.imwrite(str(d), np.full((24, 32), 100, np.uint8))
        args, expected = args + ["data.return_depth=true"], ("depth.png", "uint16")
    elif case == "empty_split":
        (root / "fire" / "TrainSplit.txt").write_text("# nothing\n")
        expected = ("TrainSplit.txt", "empty")
    elif case == "colour_not_png":  # refused when the data set is opened (its signature), not when a batch reads it
        png = root / "fire" / "seq-02" / "frame-000003.color.png"
        png.write_bytes(np.random.default_rng(45).integers(0, 256, 300, dtype=np.uint8).tobytes())
        expected = ("fire/seq-02/frame-000003.color.png", "not a PNG file")
    elif case == "unknown_key":
        args, expected = args + ["max_minute=5"], ("max_minute=5", "no setting 'max_minute'", "max_minutes")
    return args, expected


def test_train_bad_input_is_one_line_and_touches_nothing(tmp_path):
    """Ten bad inputs through the CLI (run side by side: each is a separate train.py process)."""
    procs = {}
    for case in BAD_TRAIN_INPUTS:
        work = tmp_path / case
        work.mkdir()
        args, expected = _bad_train_case(work, case)
        run = work / "run"
        run.mkdir()
        (run / "config.yaml").write_text("an earlier run's config\n")
        procs[case] = (subprocess.Popen(_train_cmd(work, *args), cwd=work, env=_env(), stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True), expected, run)
    for case, (proc, expected, run) in procs.items():
        out, err = proc.communicate(timeout=300)
        p = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
        try:
            _assert_one_line(p, *expected)
            assert (run / "config.yaml").read_text() == "an earlier run's config\n"  # not overwritten
            assert sorted(x.name for x in run.iterdir() if x.name not in (".hydra", "train.log")) == ["config.yaml"]
        except AssertionError as exc:
            raise AssertionError(f"case {case}: {exc}") from exc


def test_debug_switch_shows_the_traceback(tmp_path):
    root = _tree(tmp_path)
    p = _train(tmp_path, f"data.root={root}", "loss.beta=-1", env=_env(VS_LIGHTNING_DEBUG="1"))
    assert p.returncode != 0 and "Traceback" in p.stderr and "loss.beta=-1" in p.stderr


def test_corrupt_png_is_found_up_front_with_validate(tmp_path):
    root = _tree(tmp_path)
    (root / "fire" / "seq-02" / "frame-000003.color.png").write_bytes(b"not a png")
    (root / "chess" / "seq-03" / "frame-000004.color.png").write_bytes(b"")
    p = _train(tmp_path, f"data.root={root}", "data.validate=true")
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-3000:]
    assert "2 bad file(s)" in p.stderr
    assert "fire/seq-02/frame-000003.color.png: could not decode" in p.stderr
    assert "chess/seq-03/frame-000004.color.png: could not decode" in p.stderr


def test_data_check_cli_lists_every_bad_file(tmp_path):
    from vs_lightning.data.check import check_tree

    root = _tree(tmp_path)
    assert check_tree(root, progress=False).ok
    (root / "fire" / "seq-02" / "frame-000001.color.png").write_bytes(b"\x89PNG truncated")
    cv2.imwrite(str(root / "chess" / "seq-01" / "frame-000002.depth.png"), np.full((24, 32), 9, np.uint8))
    cv2.imwrite(str(root / "chess" / "seq-10" / "frame-000000.depth.png"), np.full((24, 32), 3, np.uint16))
    cv2.imwrite(str(root / "chess" / "seq-03" / "frame-000005.depth.png"), np.full((12, 16), 1500, np.uint16))
    (root / "fire" / "seq-04" / "frame-000002.depth.png").unlink()
    p = subprocess.run([sys.executable, "-m", "vs_lightning.data.check", str(root), "depth=true"], env=_env(),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    out = p.stdout
    assert "5 bad" in out, out
    assert "fire/seq-02/frame-000001.color.png: could not decode" in out
    assert "chess/seq-01/frame-000002.depth.png: depth has dtype uint8" in out
    assert "chess/seq-10/frame-000000.depth.png: every valid depth value is below" in out
    assert "chess/seq-03/frame-000005.depth.png: depth is 16×12 but the colour image is 32×24" in out
    assert "fire/seq-04/frame-000002.depth.png: missing" in out
    assert p.stderr.strip().splitlines()[-1] == f"error: 5 bad file(s) under {root} (listed above)"


@pytest.mark.parametrize("module,args,expected", [
    ("vs_lightning.export", [], "ckpt=PATH is required"),
    ("vs_lightning.data.render", ["trajectory=zigzag", "num_scenes=1"], "trajectory='zigzag'"),
    ("vs_lightning.report", ["eval_dir=missing_dir"], "missing_dir/medium/metrics"),
    ("vs_lightning.report", ["eval_dirr=x"], "eval_dirr=x: no setting 'eval_dirr' in report's settings; did you mean eval_dir?"),
    ("vs_lightning.data.render", ["num_scene=2"], "did you mean num_scenes?"),
    ("vs_lightning.data.check", ["ROOT", "depht=true"], "depht=true: no setting 'depht'"),
])
def test_module_clis_share_the_error_style(module, args, expected, tmp_path):
    p = subprocess.run([sys.executable, "-m", module, *args, *(["out_dir=" + str(tmp_path / "r")]
                                                              if module.endswith("render") else [])],
                       env=_env(), capture_output=True, text=True, timeout=120, cwd=tmp_path)
    _assert_one_line(p, expected)


def _run_side_by_side(cases: dict[str, list[str]], cwd: Path) -> dict[str, subprocess.CompletedProcess]:
    """Each command line as its own process, all at once (each fails in about a second)."""
    procs = {case: subprocess.Popen(cmd, cwd=cwd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                    text=True) for case, cmd in cases.items()}
    done = {}
    for case, proc in procs.items():
        out, err = proc.communicate(timeout=300)
        done[case] = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    return done


#: evaluate.py settings refused before anything is built: (arguments, words the error line must hold)
BAD_EVALUATE_SETTINGS = {
    "tier": (["tier=extreme"], ("tier='extreme'", "easy")),
    "no_episodes": (["episodes=0"], ("episodes=0",)),
    "episodes_text": (["episodes=abc"], ("episodes='abc'",)),
    "episodes_fraction": (["episodes=2.5"], ("episodes=2.5",)),
    "seed": (["seed=-1"], ("seed=-1",)),
    "camera_width": (["camera.width=1"], ("camera.width=1",)),
    "camera_height_text": (["camera.height=abc"], ("camera.height='abc'",)),
    "camera_fov": (["camera.fovy_deg=200"], ("camera.fovy_deg=200", "(1, 179)")),
    "max_iterations": (["max_iterations=0"], ("max_iterations=0",)),
    "scene_name": (["scene.name=castle"], ("scene.name", "'castle'", "house")),
    "scene_list": (["scene=all", "scene.scenes=[house,castle]"], ("scene.scenes", "'castle'")),
    "controller_names": (["controller=all", "controller.names=[cnn,magic]"], ("controller.names", "'magic'")),
    "checkpoint": (["controller.ckpt=/nowhere/model.ckpt"], ("controller.ckpt", "/nowhere/model.ckpt")),
    "lighting": (["episode.lighting=disco"], ("episode.lighting='disco'", "mixed")),
    "robot": (["robot.name=walker"], ("robot='walker'", "quadrotor")),
    # the table-top has no level view: asked for by name, it is refused before the others run
    # (scene=all alone leaves it out for a level camera)
    "quadrotor_tabletop": (["scene=all", "robot=quadrotor", "scene.scenes=[house,kitchen,tabletop]"],
                           ("robot=quadrotor", "'tabletop'", "scene.scenes=[house,kitchen]")),
    "mesh_path_missing": (["scene=mesh"], ("scene.path=...", "required")),
    "mesh_framing": (["scene=mesh", "scene.path={mesh}", "scene.framing=sideways"], ("scene.framing='sideways'",)),
    "mesh_up": (["scene=mesh", "scene.path={mesh}", "scene.up=x"], ("scene.up='x'",)),
    "figures": (["outputs.plot_episodes=-1"], ("outputs.plot_episodes=-1",)),
    # unknown config-group options: Hydra's search-path dump (exit 1) before
    "group_scene": (["scene=vssd/castle"], ("scene=vssd/castle", "config group 'scene'", "vssd/house, vssd/kitchen")),
    "group_controller": (["controller=magic"], ("controller=magic", "config group 'controller'",
                                                "all, cnn, flow_ibvs, oracle, photometric, pnp")),
    "group_robot": (["robot=walker"], ("config group 'robot'", "free_flyer, quadrotor")),
    "group_sweep": (["-m", "controller=oracle,magic"], ("controller=magic",)),
    # unknown plain keys: Hydra's "Could not override" (exit 1) before; now the closest settings
    "key_tiers": (["tiers=easy"], ("tiers=easy", "no setting 'tiers'", "did you mean tier?", "evaluate.py --help")),
    "key_episodes": (["episodes_per_scene=3"], ("episodes_per_scene=3", "did you mean episodes?")),
    "key_after_groups": (["scene=all", "controller=oracle", "seeed=1"], ("seeed=1", "did you mean seed")),
}


def test_evaluate_refuses_every_bad_setting_before_building_anything(tmp_path):
    """Each bad setting: one `error:` line, exit 2, and out_dir never created (nothing was built
    or written; Hydra's own run folder is elsewhere)."""
    from mesh_files import write_textured_obj

    mesh = write_textured_obj(tmp_path / "mesh")
    cases = {case: [sys.executable, str(REPO / "evaluate.py"), *(a.format(mesh=mesh) for a in args),
                    f"out_dir={tmp_path / case / 'out'}", f"hydra.run.dir={tmp_path / case / 'hydra'}"]
             for case, (args, _) in BAD_EVALUATE_SETTINGS.items()}
    for case, p in _run_side_by_side(cases, tmp_path).items():
        try:
            _assert_one_line(p, *BAD_EVALUATE_SETTINGS[case][1])
            assert len(p.stderr.strip().splitlines()) == 1, p.stderr  # no search-path dump, no bar
            assert not (tmp_path / case / "out").exists()
        except AssertionError as exc:
            raise AssertionError(f"case {case}: {exc}") from exc


def test_an_error_during_the_episodes_prints_below_the_progress_bar(tmp_path):
    """A mesh that passes every check but has no triangles fails when its scene is built, while
    the progress bar is drawn: the error line must not be glued to the bar's line."""
    (tmp_path / "empty.obj").write_text("# no faces\n")
    p = subprocess.run([sys.executable, str(REPO / "evaluate.py"), "scene=mesh", f"scene.path={tmp_path / 'empty.obj'}",
                        "controller=oracle", "progress=true", f"out_dir={tmp_path / 'out'}"], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=300)
    _assert_one_line(p, "scene.path=", "no triangles")
    assert "servo episodes" in p.stderr  # the bar was drawn, and ended before the error


def test_train_and_diagnose_refuse_unknown_options_and_bad_settings(tmp_path):
    """Unknown config-group options of train.py and diagnose.py, and diagnose.py's settings
    (checked before the estimator loads: out_dir is never created)."""
    train = [sys.executable, str(REPO / "train.py")]
    diagnose = [sys.executable, str(REPO / "diagnose.py"), f"out_dir={tmp_path / 'diag'}",
                f"hydra.run.dir={tmp_path / 'hydra'}"]  # Hydra's own folder: elsewhere
    cases = {
        "model": (train + ["model=flownet_huge"],
                  ("model=flownet_huge", "config group 'model'", "flownet, flownet_small, flownetc_rigid")),
        "experiment": (train + ["+experiment=nope"], ("experiment=nope", "config group 'experiment'", "cpu, cpu_long")),
        "data": (train + ["data=imagenet", "model=flownet_small"], ("data=imagenet", "sevenscenes, synthetic")),
        "init_weights": (train + [f"init_weights={tmp_path / 'none.ckpt'}", f"hydra.run.dir={tmp_path / 'run'}"],
                         ("init_weights=", "none.ckpt: no such file")),
        "diagnose_paths": (diagnose + ["paths=elsewhere"], ("paths=elsewhere", "config group 'paths'", "default")),
        "diagnose_scene": (diagnose + ["scenes=[castle]"], ("scenes=['castle']", "house")),
        "diagnose_views": (diagnose + ["views_per_scene=abc"], ("views_per_scene=abc",)),
        "diagnose_seed": (diagnose + ["seed=1.5"], ("seed=1.5",)),
        "diagnose_estimator": (diagnose + ["estimator=magic"], ("estimator='magic'", "oracle")),
        "diagnose_key": (diagnose + ["view_per_scene=2"], ("view_per_scene=2", "did you mean views_per_scene?")),
        "train_key": (train + ["max_step=5", f"hydra.run.dir={tmp_path / 'run'}"], ("max_step=5", "no setting 'max_step'")),
    }
    for case, p in _run_side_by_side({c: cmd for c, (cmd, _) in cases.items()}, tmp_path).items():
        try:
            _assert_one_line(p, *cases[case][1])
            assert len(p.stderr.strip().splitlines()) == 1, p.stderr
        except AssertionError as exc:
            raise AssertionError(f"case {case}: {exc}") from exc
    assert not (tmp_path / "diag").exists()


def test_closest_keys_by_whole_name_and_by_last_part():
    from vs_lightning.cli import closest_keys

    known = ["tier", "episodes", "seed", "camera", "camera.width", "camera.height", "episode", "episode.lighting"]
    assert closest_keys("tiers", known) == ["tier"]
    assert closest_keys("episodes_per_scene", known) == ["episodes"]
    assert closest_keys("widht", known) == ["camera.width"]  # by the last part of a dotted name
    assert closest_keys("zzz", known) == []


def test_known_keys_and_additions_pass_the_unknown_key_check(tmp_path):
    """What Hydra accepts is not refused: known keys (top-level and dotted), a group's keys after
    choosing it, a `+key` addition (evaluate.py --cfg job composes and prints without running)."""
    p = subprocess.run([sys.executable, str(REPO / "evaluate.py"), "tier=easy", "episodes=2", "camera.width=96",
                        "scene=all", "+extra_note=1", "--cfg", "job"], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "tier: easy" in p.stdout and "extra_note: 1" in p.stdout
