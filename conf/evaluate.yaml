# Servo benchmark (the protocol: docs/benchmark.md).
#
#   python evaluate.py scene=vssd/house                       # CNN, medium tier, 10 episodes
#   python evaluate.py scene=all controller=oracle tier=easy episodes=20 seed=1
#   python evaluate.py scene=all controller=all               # every controller, identical episodes
#   python evaluate.py episode=paper_house scene=vssd/house   # the paper's House case
#   python evaluate.py scene=mesh scene.path=model.glb robot=quadrotor out_dir=outputs/my_run
#
# The benchmark writes episodes.csv, metrics.json and cache/ into out_dir as episodes finish (a
# rerun skips finished ones); then the figures step draws plots/, images/, qualitative_grid.png
# and episode.mp4 from them (python -m vs_lightning.viz.benchmark out_dir=... redraws).
defaults:
  - _self_
  - paths: default
  - scene: vssd/house
  - controller: cnn
  - robot: free_flyer
  - episode: random

tier: medium            # easy | medium | hard (ignored by episode=paper_house)
episodes: 10            # per scene
seed: 0
max_iterations: 200
out_dir: ${paths.root_dir}/outputs/evaluate/${scene.name}_${controller.name}_${tier}
camera:                 # the rendered camera (the CNN resizes to its own input size)
  width: 160
  height: 120
  fovy_deg: 60.0
outputs:
  plot_episodes: 3      # Fig.-4-style plots and image sets for the first N episodes per scene/controller
  grid_rows: 10         # rows of the qualitative grid (Fig. 3)
  video: true           # MP4 (GIF fallback) of the first episode
progress: true
# A rerun skips finished episodes made by the same code, settings and checkpoint (out_dir/run.json);
# episodes made otherwise are an error, or with restart_stale=true are run again (dvc repro passes it).
restart_stale: false
# true: our errors show their full traceback too (same as VS_LIGHTNING_DEBUG=1)
debug: false

hydra:
  run:
    dir: ${out_dir}/.hydra_run
  output_subdir: null
  job:
    chdir: false
