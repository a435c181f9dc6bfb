"""Tests for vs_lightning.viz on synthetic episode results (no renderer, no GPU)."""
from __future__ import annotations

import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest

from vs_lightning.servo.runner import EpisodeResult
from vs_lightning.viz import plots, video


def fake_result(index=0, scene="chess", controller="dvs", n=30, size=(48, 64), success=True, seed=0,
                images=True) -> EpisodeResult:
    rng = np.random.default_rng(seed)
    decay = np.exp(-np.arange(n) / 5.0)
    twist = np.column_stack([1e-3 * decay * s for s in (1.0, -0.5, 0.3)]
                            + [1e-2 * decay * s for s in (0.2, -0.1, 0.4)])
    goal = np.array([0.1, 0.2, 1.0])
    position = goal + np.outer(decay, [0.05, -0.03, 0.02])
    h, w = size
    desired = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    initial = np.roll(desired, 5, axis=1)
    final = np.clip(desired.astype(int) + rng.integers(-3, 4, (h, w, 3)), 0, 255).astype(np.uint8)
    return EpisodeResult(
        key=f"{scene}/{index}", scene=scene, controller=controller, index=index, tier="easy", seed=seed,
        iterations=n, initial_translation_mm=60.0, initial_rotation_deg=5.0,
        final_translation_mm=float(60 * decay[-1]) if n else 60.0,
        final_rotation_deg=float(5 * decay[-1]) if n else 5.0,
        desired_distance_m=1.0, success=success, precise=success, converged=success,
        failure="" if success else "did not converge in max iterations",
        ms_render=1.0, ms_estimate=2.0, ms_control=0.1, final_delta=[0.0] * 6,
        traces={"twist": twist, "t_err_mm": 60 * decay, "r_err_deg": 5 * decay,
                "photometric": 1e4 * decay ** 2 + 1e-2, "position": position},
        images={"initial": initial, "desired": desired, "final": final} if images else {},
    )


def read_png(path):
    assert path.exists() and path.stat().st_size > 0
    img = iio.imread(path)
    assert img.ndim == 3 and img.shape[0] > 0 and img.shape[1] > 0
    return img


def test_package_import_is_light():
    code = ("import sys, vs_lightning.viz as v; assert 'matplotlib' not in sys.modules; "
            "assert 'imageio' not in sys.modules; assert callable(v.plot_episode) and callable(v.episode_video); "
            "assert 'matplotlib.pyplot' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
    import vs_lightning.viz as viz

    with pytest.raises(AttributeError):
        viz.does_not_exist  # noqa: B018


def test_plot_episode(tmp_path):
    r = fake_result()
    out = plots.plot_episode(r, r.traces["position"][-1], tmp_path / "sub" / "episode.png")
    img = read_png(out)
    assert img.shape[:2] == (900, 1600)
    # what is drawn: velocities in mm/iter and deg/iter, the three error traces (errors on log
    # axes), the trajectory with its start, end and goal, and the outcome in the title
    fig = plots.episode_figure(r, r.traces["position"][-1])
    v, w, photo, t_err, r_err, traj = fig.axes
    for ax, block, scale in ((v, r.traces["twist"][:, :3], 1000.0), (w, r.traces["twist"][:, 3:], 180 / np.pi)):
        assert len(ax.lines) == 3 + 1  # three components and the zero line
        for k in range(3):
            np.testing.assert_allclose(ax.lines[k].get_ydata(), scale * block[:, k])
    for ax, name in ((photo, "photometric"), (t_err, "t_err_mm"), (r_err, "r_err_deg")):
        np.testing.assert_allclose(ax.lines[0].get_ydata(), r.traces[name])
    assert t_err.get_yscale() == r_err.get_yscale() == "log" and photo.get_yscale() == "log"  # spans 6 decades
    x, y, z = traj.lines[0].get_data_3d()
    np.testing.assert_allclose(np.stack([x, y, z], 1), r.traces["position"])
    assert [t.get_text() for t in traj.get_legend().get_texts()] == ["camera", "start", "end", "goal"]
    title = fig._suptitle.get_text()
    assert title.startswith("chess / dvs / episode 0 — precise") and f"{r.final_translation_mm:.1f} mm" in title


def test_plot_episode_empty_traces(tmp_path):
    r = fake_result(n=0, success=False)
    r.traces = {k: np.zeros((0,) + v.shape[1:]) for k, v in r.traces.items()}
    read_png(plots.plot_episode(r, np.zeros(3), tmp_path / "empty.png"))
    fig = plots.episode_figure(r, np.zeros(3))
    for ax in fig.axes[:5]:  # every trace panel says so instead of drawing an empty axis
        assert not ax.lines and [t.get_text() for t in ax.texts] == ["no data"]
    assert [t.get_text() for t in fig.axes[5].get_legend().get_texts()] == ["goal"]


def test_save_episode_images(tmp_path):
    r = fake_result()
    paths = plots.save_episode_images(r, tmp_path, "ep")
    assert set(paths) == {"initial", "desired", "final", "diff_initial", "diff_final"}
    for name, p in paths.items():
        assert p.name == f"ep_{name}.png"
        assert read_png(p).shape[:2] == (48, 64)
    diff = iio.imread(paths["diff_final"])
    np.testing.assert_array_equal(diff, np.abs(r.images["final"].astype(int) - r.images["desired"]))
    assert diff.max() <= 3  # raw, not stretched
    stretched = plots.save_episode_images(r, tmp_path, "st", stretch=True)
    assert iio.imread(stretched["diff_final"]).max() == 255
    default = plots.save_episode_images(r, tmp_path / "d")
    assert default["initial"].name == "chess_dvs_000_initial.png"


def test_save_episode_images_needs_images(tmp_path):
    with pytest.raises(ValueError, match="record_images"):
        plots.save_episode_images(fake_result(images=False), tmp_path, "x")


@pytest.mark.parametrize("n_rows", [1, 3])
def test_qualitative_grid_size(tmp_path, n_rows):
    results = [fake_result(index=i, scene=("chess", "fire")[i % 2], success=i % 2 == 0) for i in range(n_rows)]
    out = plots.qualitative_grid(results, tmp_path / f"grid{n_rows}.png", height=64)
    cell_w = round(64 * 64 / 48)
    assert read_png(out).shape[:2] == plots.grid_size(n_rows, 64, cell_w)
    h, w = plots.grid_size(n_rows, 64, cell_w)
    assert w == plots.GRID_LABEL_W + 5 * cell_w + 4 * plots.GRID_GAP + plots.GRID_MARGIN
    assert h == plots.GRID_TITLE_H + n_rows * 64 + (n_rows - 1) * plots.GRID_GAP + plots.GRID_MARGIN


def test_qualitative_grid_mixed_sizes_and_max_rows(tmp_path):
    results = [fake_result(index=i, scene="chess", size=(48, 64)) for i in range(4)]
    results += [fake_result(index=i, scene="heads", size=(30, 90)) for i in range(4)]
    results.append(fake_result(index=9, images=False))
    out = plots.qualitative_grid(results, tmp_path / "grid.png", max_rows=3, height=40)
    cell_w = max(round(64 * 40 / 48), round(90 * 40 / 30))
    assert read_png(out).shape[:2] == plots.grid_size(3, 40, cell_w)
    rows = plots._select_rows(results, 3)
    assert [r.scene for r in rows] == ["chess", "heads", "chess"]  # round-robin over scenes
    with pytest.raises(ValueError):
        plots.qualitative_grid([fake_result(images=False)], tmp_path / "none.png")


def test_episode_video_mp4(tmp_path):
    r = fake_result(size=(47, 63))  # odd size: padded to even for H.264
    frames = [np.roll(r.images["desired"], s, axis=1) for s in range(5, 0, -1)]
    out = video.episode_video(frames, r.images["desired"], tmp_path / "ep.mp4", fps=5)
    assert out.suffix == ".mp4" and out.stat().st_size > 0
    first = next(iter(iio.imiter(out, plugin="pyav") if _has_pyav() else _ffmpeg_frames(out)))
    assert first.shape[:2] == (48, 3 * 63 + 1)


def _has_pyav():
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


def _ffmpeg_frames(path):
    import imageio.v2 as iio2

    reader = iio2.get_reader(path, format="FFMPEG")
    try:
        yield reader.get_data(0)
    finally:
        reader.close()


def test_episode_video_gif_fallback(tmp_path, monkeypatch):
    import imageio.v2 as iio2

    def broken(*args, **kwargs):
        raise RuntimeError("no ffmpeg here")

    monkeypatch.setattr(iio2, "get_writer", broken)
    r = fake_result()
    with pytest.warns(RuntimeWarning, match="GIF"):
        out = video.episode_video([r.images["initial"], r.images["final"]], r.images["desired"],
                                  tmp_path / "ep.mp4")
    assert out.suffix == ".gif" and out.stat().st_size > 0
    assert not (tmp_path / "ep.mp4").exists()
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 2 and frames.shape[1:3] == (48, 3 * 64)
    with pytest.raises(ValueError):
        video.episode_video([], r.images["desired"], tmp_path / "none.mp4")


def test_bar_chart(tmp_path):
    metrics = {
        "dvs": {"success_rate": 0.8, "precise_rate": 0.5, "median_translation_error_mm": 2.0,
                "median_rotation_error_deg": 0.1, "ms_per_iteration": {"total": 12.0}},
        "learned": {"success_rate": 0.6, "precise_rate": 0.1, "median_translation_error_mm": 300.0,
                    "median_rotation_error_deg": 3.0, "ms_per_iteration": {"total": 4.0}},
        "partial": {"success_rate": 0.2},  # missing metrics show as n/a
    }
    needs = {"dvs": "images/intrinsics/depth", "learned": "images"}
    read_png(plots.bar_chart(metrics, tmp_path / "bars.png", needs=needs, title="benchmark"))
    assert np.isnan(plots._lookup(metrics["partial"], "ms_per_iteration.total"))
    assert plots._lookup(metrics["dvs"], "ms_per_iteration.total") == 12.0  # exact: the value read back
    fig = plots.bar_figure(metrics, needs=needs, title="benchmark")
    assert len(fig.axes) == len(plots.BAR_METRICS)
    by_title = {ax.get_title(): ax for ax in fig.axes}
    for (key, label, scale), ax in zip(plots.BAR_METRICS, fig.axes):
        heights = [b.get_height() for b in ax.patches]
        expected = [np.nan_to_num(plots._lookup(metrics[n], key) * scale) for n in metrics]
        np.testing.assert_allclose(heights, expected)  # one bar per controller, in order
        # the controller without this metric says so
        assert ax.texts[-1].get_text() == ("20" if key == "success_rate" else "n/a")
    assert "(images/intrinsics/depth)" in by_title[plots.BAR_METRICS[0][1]].get_xticklabels()[0].get_text()
    assert len(fig.axes[0].texts) == 3 and fig.axes[0].texts[0].get_text() == "80"


def test_success_by_scene_chart(tmp_path):
    table = {"chess": {"dvs": 0.9, "learned": 0.7}, "fire": {"dvs": 0.5}, "heads": {"learned": 1.0, "pbvs": 1.0}}
    read_png(plots.success_by_scene_chart(table, tmp_path / "scenes.png"))
    ax = plots.success_by_scene_figure(table).axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["chess", "fire", "heads"]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["dvs", "learned", "pbvs"]
    heights = np.array([b.get_height() for b in ax.patches]).reshape(3, 3)  # controller × scene
    np.testing.assert_allclose(heights, [[90, 50, 0], [70, 0, 100], [0, 0, 100]])  # gaps where a controller is missing


def test_training_curves(tmp_path):
    csv_path = tmp_path / "version_0" / "metrics.csv"
    csv_path.parent.mkdir()
    csv_path.write_text(
        "epoch,step,train/loss,val/trans_err_median_cm,val/rot_err_median_deg,lr-Adam\n"
        "0,9,2.5,,,0.001\n"
        "0,19,1.2,,,0.001\n"
        "0,19,,12.0,4.0,\n"
        "1,29,nan,,,0.0005\n"
        "1,39,0.02,,,0.0005\n"
        "1,39,,6.0,2.5,\n")
    read_png(plots.training_curves(csv_path, tmp_path / "curves.png"))
    series, xname = plots._read_metrics_csv(csv_path)
    assert xname == "step"
    np.testing.assert_array_equal(series["train/loss"][0], [9, 19, 39])
    np.testing.assert_array_equal(series["val/rot_err_median_deg"][1], [4.0, 2.5])  # exact: values read back from the CSV


def test_training_curves_missing_columns(tmp_path):
    csv_path = tmp_path / "metrics.csv"
    csv_path.write_text("epoch,train/loss_step\n0,1.0\n0,\n1,0.5\n")
    read_png(plots.training_curves(csv_path, tmp_path / "curves.png"))
    series, xname = plots._read_metrics_csv(csv_path)
    assert xname == "epoch" and list(series) == ["train/loss_step"]
    empty = tmp_path / "empty.csv"
    empty.write_text("step,train/loss\n")
    read_png(plots.training_curves(empty, tmp_path / "empty.png"))


def test_agg_canvas():
    fig = plots._figure((2, 2))
    assert type(fig.canvas).__name__ == "FigureCanvasAgg"
