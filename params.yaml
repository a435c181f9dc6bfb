# Knobs of the DVC pipeline (dvc.yaml). Change one and `dvc repro` reruns only the stages that
# depend on it, e.g. `dvc exp run -S evaluate.episodes=20` or edit and `dvc repro`.
render:                    # python -m vs_lightning.data.render (see RenderConfig)
  num_scenes: 300          # many short sequences: relative geometry, not memorised scenes
  frames_per_sequence: 24
  test_frames_per_sequence: 12
  width: 128
  height: 96
  seed: 0
  trajectory: mixed        # half handheld walks, half servo-shaped convergence paths (docs/model.md)
  relight_fraction: 0.3    # frames under other lights than their scene's own: relit pairs (docs/model.md)
  blank_room_fraction: 0.15  # scenes that are blank rooms: the textureless kitchen's kind (docs/model.md)
train:                     # python train.py experiment=cpu + these overrides
  experiment: cpu
  max_steps: 1200          # = the preset's (conf/experiment/cpu.yaml)
  # wall-clock cap in minutes, a safety net rather than the schedule (null: none). Raise it with
  # max_steps: `dvc exp run -S train.max_steps=3000 -S train.max_minutes=120`. A run that hits it
  # says so in its log, in metrics.json (status time_limit) and in the report's header.
  max_minutes: 45
  seed: 42
  extra: ''                # more train.py overrides, e.g. 'loss.beta=10' 
diagnose:                  # python diagnose.py (estimator contraction; scenes and camera: evaluate's)
  views_per_scene: 6
  lighting_views_per_scene: 8   # lighting=mixed: two views per scene under each of the four lightings
  seed: 1
  # the servo loop's estimator, reported beside the network's own: conf/controller/cnn.yaml's
  # controller.photometric.iterations (keep the two equal)
  photometric_iterations: 5
  # ... and with the loop's keyframe this far away (diagnose.py keyframe_mm): conf/controller/cnn.yaml's
  # controller.keyframe_depth.baseline_mm (keep the two equal)
  keyframe_mm: 30
evaluate:                  # python evaluate.py scene=all controller=all
  tier: medium
  episodes: 6              # per scene, identical for every controller
  seed: 0
  # strings (DVC interpolates no lists). 'null': every held-out scene (the registry,
  # vs_lightning.sim.vssd.BUILDERS) and every controller of conf/controller/all.yaml; or a subset,
  # e.g. '[house,kitchen]', '[cnn,pnp]' (docs/extending.md: adding a scene or a controller)
  scenes: 'null'
  controllers: 'null'
  extra: ''                # more evaluate.py overrides, e.g. 'max_iterations=100'
  jobs: 2                  # benchmark runs side by side (1: one after another)
  # Fig.-4 plots + image sets of the medium run's first N episodes per scene and controller: a
  # plot costs ~2 s of matplotlib on the 2-core machine, so 3 (evaluate.py's default) were
  # 90 plots, ~3 min of the stage's CPU time
  plot_episodes: 1
  lighting_episodes: 4     # per scene, episode.lighting=mixed: one per lighting condition (dim, bright, moved, tinted)
  tier_episodes: 2         # per scene, easy and hard tiers
  quadrotor_episodes: 2    # per scene, robot=quadrotor, the medium tier
  # 'null': every held-out scene a level (quadrotor) camera has a view of: all but the table-top,
  # whose desired views look down at the table (vs_lightning.sim.vssd.NO_LEVEL_VIEW)
  quadrotor_scenes: 'null'
  camera_width: 160
  camera_height: 120
