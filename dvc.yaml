# The main job: render data → train → servo benchmark → report.  `dvc repro` (or `make demo`).
stages:
  prepare:
    cmd: >-
      python -m vs_lightning.data.render out_dir=data/synthetic
      num_scenes=${render.num_scenes} frames_per_sequence=${render.frames_per_sequence}
      test_frames_per_sequence=${render.test_frames_per_sequence} train_sequences=1 test_sequences=1
      width=${render.width} height=${render.height} seed=${render.seed} trajectory=${render.trajectory}
      relight_fraction=${render.relight_fraction} blank_room_fraction=${render.blank_room_fraction} overwrite=true
      stats_out=outputs/prepare/motion_stats.json
    # the renderer resumes a killed run scene by scene; it starts over itself when its settings or
    # code changed (overwrite=true, generator.json), so dvc keeps the folder between runs (persist)
    deps:
      - src/vs_lightning/data/render.py
      - src/vs_lightning/data/files.py
      - src/vs_lightning/data/layout.py
      - src/vs_lightning/sim
      - src/vs_lightning/camera.py
      - src/vs_lightning/geometry.py
      - src/vs_lightning/geometry_torch.py
      - src/vs_lightning/provenance.py
      - src/vs_lightning/cli.py
      - src/vs_lightning/errors.py
    params:
      - render
    outs:
      - data/synthetic:
          persist: true
      - outputs/prepare/motion_stats.json:   # the pairs' motion histogram
          cache: false

  train:
    cmd: >-
      python train.py experiment=${train.experiment} hydra.run.dir=outputs/train
      data.root=data/synthetic trainer.max_steps=${train.max_steps} max_minutes=${train.max_minutes}
      seed=${train.seed} ${train.extra}
    # starts from scratch: checkpoints of other data or settings must not be resumed
    deps:
      - data/synthetic
      - train.py
      - conf/train.yaml
      - conf/experiment
      - conf/model
      - conf/loss
      - conf/optim
      - conf/scheduler
      - conf/data
      - conf/trainer
      - src/vs_lightning/models
      - src/vs_lightning/data/datamodule.py
      - src/vs_lightning/data/render.py   # train.py renders missing data (its data step)
      - src/vs_lightning/sim
      - src/vs_lightning/preprocess.py
      - src/vs_lightning/data/files.py
      - src/vs_lightning/data/layout.py
      - src/vs_lightning/data/pairs.py
      - src/vs_lightning/data/transforms.py
      - src/vs_lightning/camera.py
      - src/vs_lightning/geometry.py
      - src/vs_lightning/geometry_torch.py
      - src/vs_lightning/cli.py
      - src/vs_lightning/errors.py
    params:
      - train
    outs:
      - outputs/train/checkpoints
      - outputs/train/metrics.json:   # status, steps, validation metrics (the headline: report's)
          cache: false
    plots:
      # Lightning's CSVLogger: train, lr and val metrics in separate rows at the same step
      - outputs/train/csv/metrics.csv:
          cache: false
          x: step
          y: val/pose_err     # the checkpoint monitor; `dvc plots show -y train/loss` for the loss

  evaluate:
    # six benchmark runs into their own folders, two at a time (one core each; the 2-core
    # machine's second core idled while DVC ran them one after another): vs_lightning/side_by_side.py
    cmd: >-
        python -m vs_lightning.side_by_side --jobs ${evaluate.jobs} --logs outputs/logs/evaluate
        "python evaluate.py scene=all controller=all 'controller.names=${evaluate.controllers}'
        'scene.scenes=${evaluate.scenes}' tier=${evaluate.tier} episodes=${evaluate.episodes}
        seed=${evaluate.seed} camera.width=${evaluate.camera_width}
        camera.height=${evaluate.camera_height} out_dir=outputs/evaluate/medium progress=false
        restart_stale=true outputs.plot_episodes=${evaluate.plot_episodes} ${evaluate.extra}"
        "python evaluate.py scene=all controller=all episode.lighting=mixed
        'controller.names=${evaluate.controllers}' 'scene.scenes=${evaluate.scenes}'
        tier=${evaluate.tier} episodes=${evaluate.lighting_episodes} seed=${evaluate.seed}
        camera.width=${evaluate.camera_width} camera.height=${evaluate.camera_height}
        out_dir=outputs/evaluate/lighting progress=false restart_stale=true outputs.video=false
        outputs.plot_episodes=0 ${evaluate.extra}"
        "python evaluate.py scene=all controller=all robot=quadrotor
        'controller.names=${evaluate.controllers}' 'scene.scenes=${evaluate.quadrotor_scenes}'
        tier=${evaluate.tier} episodes=${evaluate.quadrotor_episodes} seed=${evaluate.seed}
        camera.width=${evaluate.camera_width} camera.height=${evaluate.camera_height}
        out_dir=outputs/evaluate/quadrotor progress=false restart_stale=true outputs.video=false
        outputs.plot_episodes=0 ${evaluate.extra}"
        "python evaluate.py scene=all controller=all 'controller.names=${evaluate.controllers}'
        'scene.scenes=${evaluate.scenes}' tier=easy episodes=${evaluate.tier_episodes}
        seed=${evaluate.seed} camera.width=${evaluate.camera_width}
        camera.height=${evaluate.camera_height} out_dir=outputs/evaluate/easy progress=false
        restart_stale=true outputs.video=false outputs.plot_episodes=0 ${evaluate.extra}"
        "python evaluate.py scene=all controller=all 'controller.names=${evaluate.controllers}'
        'scene.scenes=${evaluate.scenes}' tier=hard episodes=${evaluate.tier_episodes}
        seed=${evaluate.seed} camera.width=${evaluate.camera_width}
        camera.height=${evaluate.camera_height} out_dir=outputs/evaluate/hard progress=false
        restart_stale=true outputs.video=false outputs.plot_episodes=0 ${evaluate.extra}"
        "python evaluate.py scene=vssd/house episode=paper_house controller=all
        'controller.names=${evaluate.controllers}' seed=${evaluate.seed}
        camera.width=${evaluate.camera_width} camera.height=${evaluate.camera_height}
        out_dir=outputs/evaluate/paper_house progress=false restart_stale=true ${evaluate.extra}"
    # each run resumes from its out_dir (episodes.csv): episodes made by other code, settings or
    # checkpoint are run again (restart_stale=true, run.json), so dvc keeps the folder (persist)
    deps:
      - outputs/train/checkpoints
      - evaluate.py
      - conf/evaluate.yaml
      - conf/controller
      - conf/scene
      - conf/robot
      - conf/episode
      - conf/paths
      - src/vs_lightning/side_by_side.py
      - src/vs_lightning/servo
      - src/vs_lightning/sim
      - src/vs_lightning/models
      - src/vs_lightning/viz
      - src/vs_lightning/camera.py
      - src/vs_lightning/preprocess.py
      - src/vs_lightning/geometry.py
      - src/vs_lightning/geometry_torch.py
      - src/vs_lightning/provenance.py
      - src/vs_lightning/cli.py
      - src/vs_lightning/errors.py
    params:
      - evaluate
    outs:
      - outputs/evaluate:
          persist: true

  diagnose:
    # estimator contraction: error ratio per displacement size on held-out views (a fast proxy
    # for servo success); the benchmark's scenes and camera, its own seeds
    # the same light, the current views under other lights than the desired one (dim, bright,
    # moved, tinted in turn), and the servo loop's estimator (the network's estimate refined on the
    # images, controller.photometric), and that with the loop's keyframe (controller.keyframe_depth):
    # four one-thread runs, two at a time (vs_lightning/side_by_side.py)
    cmd: >-
        python -m vs_lightning.side_by_side --jobs ${evaluate.jobs} --logs outputs/logs/diagnose
        "python diagnose.py ckpt=outputs/train/checkpoints/best.ckpt out_dir=outputs/diagnose progress=false
        'scenes=${evaluate.scenes}' camera.width=${evaluate.camera_width} camera.height=${evaluate.camera_height}
        views_per_scene=${diagnose.views_per_scene} seed=${diagnose.seed}"
        "python diagnose.py ckpt=outputs/train/checkpoints/best.ckpt out_dir=outputs/diagnose/lighting progress=false
        'scenes=${evaluate.scenes}' camera.width=${evaluate.camera_width} camera.height=${evaluate.camera_height}
        views_per_scene=${diagnose.lighting_views_per_scene} seed=${diagnose.seed} lighting=mixed"
        "python diagnose.py ckpt=outputs/train/checkpoints/best.ckpt out_dir=outputs/diagnose/refined progress=false
        'scenes=${evaluate.scenes}' camera.width=${evaluate.camera_width} camera.height=${evaluate.camera_height}
        views_per_scene=${diagnose.views_per_scene} seed=${diagnose.seed}
        photometric.iterations=${diagnose.photometric_iterations}"
        "python diagnose.py ckpt=outputs/train/checkpoints/best.ckpt out_dir=outputs/diagnose/keyframe progress=false
        'scenes=${evaluate.scenes}' camera.width=${evaluate.camera_width} camera.height=${evaluate.camera_height}
        views_per_scene=${diagnose.views_per_scene} seed=${diagnose.seed} backend=onnx
        photometric.iterations=${diagnose.photometric_iterations} keyframe_mm=${diagnose.keyframe_mm}"
    deps:
      - outputs/train/checkpoints/best.ckpt
      - diagnose.py
      - src/vs_lightning/side_by_side.py
      - conf/diagnose.yaml
      - src/vs_lightning/servo/contraction
      - src/vs_lightning/viz/contraction.py
      - src/vs_lightning/servo/cnn
      - src/vs_lightning/servo/controllers.py
      - src/vs_lightning/servo/features.py
      - src/vs_lightning/servo/task.py
      - src/vs_lightning/servo/cnn/int8.py
      - src/vs_lightning/servo/episodes.py
      - src/vs_lightning/servo/benchmark/evaluate.py
      - src/vs_lightning/sim
      - src/vs_lightning/models
      - src/vs_lightning/camera.py
      - src/vs_lightning/preprocess.py
      - src/vs_lightning/geometry.py
      - src/vs_lightning/geometry_torch.py
      - src/vs_lightning/cli.py
      - src/vs_lightning/errors.py
    params:
      - diagnose
      - evaluate.jobs
      - evaluate.scenes
      - evaluate.camera_width
      - evaluate.camera_height
    outs:
      - outputs/diagnose/samples.csv:
          cache: false
      - outputs/diagnose/lighting:
          cache: false
      - outputs/diagnose/refined:
          cache: false
      - outputs/diagnose/keyframe:
          cache: false
      - outputs/diagnose/contraction.json:   # per size and scene (the headline: report's)
          cache: false
    plots:
      - outputs/diagnose/contraction.png:
          cache: false

  report:
    cmd: >-
      python -m vs_lightning.report eval_dir=outputs/evaluate train_dir=outputs/train diag_dir=outputs/diagnose
      out_dir=outputs/report
    deps:
      - outputs/evaluate
      - outputs/diagnose
      - outputs/train/metrics.json
      - src/vs_lightning/report.py
      - src/vs_lightning/headline.py
      - src/vs_lightning/viz
      - src/vs_lightning/geometry.py
      - src/vs_lightning/geometry_torch.py
      - src/vs_lightning/cli.py
      - src/vs_lightning/errors.py
      - src/vs_lightning/servo/runner.py
      - src/vs_lightning/servo/benchmark/results.py
      - src/vs_lightning/servo/contraction
      - src/vs_lightning/servo/controllers.py
      - src/vs_lightning/servo/features.py
      - src/vs_lightning/servo/task.py
    outs:
      - outputs/report/figures:
          cache: false
      - outputs/report/report.md:
          cache: false
      # the full results: per controller, per scene, the House case
      - outputs/report/metrics.json:
          cache: false
    # the pipeline's only metrics, what `dvc metrics show`, `dvc metrics diff` and `dvc exp show`
    # compare: the headline, a few numbers per controller, the training and each diagnostic run
    # picked from the full JSON files (vs_lightning/headline.py), one file per row. In DVC's cache,
    # unlike the files above: outputs/ is not in git, and `dvc exp show` reads an experiment's
    # metrics from its commit or the cache
    metrics:
      - outputs/report/headline
    plots:
      - outputs/report/success_by_scene.csv:
          cache: false
          template: bar_horizontal
          x: success_rate
          y: scene

plots:
  - outputs/report/figures/qualitative_grid.png
  - outputs/report/figures/comparison.png
