# Knobs of the DVC pipeline (dvc.yaml). Change one and `dvc repro` reruns only the stages that
# depend on it, e.g. `dvc exp run -S train.max_steps=6000` or edit and `dvc repro`.
render:                    # python -m vs_lightning.data.render (see RenderConfig)
  num_scenes: 300          # many short sequences: relative geometry, not memorised scenes
  frames_per_sequence: 24
  test_frames_per_sequence: 12
  width: 128
  height: 96
  seed: 0
  trajectory: mixed        # half handheld walks, half servo-shaped convergence paths (docs/model.md)
  relight_fraction: 0.3    # frames under other lights than their scene's own: relit pairs (docs/model.md)
train:                     # python train.py experiment=cpu + these overrides
  experiment: cpu
  max_steps: 1200         # = the preset; 14 min on the 2-core machine on 2026-12-16 (0.71 s/step)
  seed: 42
  extra: ''                # more train.py overrides, e.g. 'loss.beta=10' 
diagnose:                  # python diagnose.py (estimator contraction; scenes and camera: evaluate's)
  views_per_scene: 6
  lighting_views_per_scene: 8   # lighting=mixed: two views per scene under each of the four lightings
  seed: 1
evaluate:                  # python evaluate.py scene=all controller=all
  tier: medium
  episodes: 6              # per scene, identical for every controller
  seed: 0
  scenes: '[house,kitchen,outdoor,office,objects,tabletop]'   # strings: DVC interpolates no lists
  controllers: '[cnn,oracle,pnp,photometric,flow_ibvs]'
  extra: ''                # more evaluate.py overrides, e.g. 'max_iterations=100'
  lighting_episodes: 4     # per scene, episode.lighting=mixed: one per lighting condition (dim, bright, moved, tinted)
  tier_episodes: 2         # per scene, easy and hard tiers
  quadrotor_episodes: 2    # per scene, robot=quadrotor, the medium tier
  # the table-top's desired views look down at the table: a level (quadrotor) camera cannot hold them
  quadrotor_scenes: '[house,kitchen,outdoor,office,objects]'
  camera_width: 160
  camera_height: 120
