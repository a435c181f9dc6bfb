# Estimator contraction diagnostic (a fast proxy for servo success; see
# src/vs_lightning/servo/contraction.py). Per displacement size, on held-out views of the VSSD
# evaluation scenes: error ratio |estimate − truth| / |truth| (0 = oracle, 1 = no motion).
#
#   python diagnose.py                                          # the pipeline's CNN checkpoint
#   python diagnose.py ckpt=outputs/runs/train/<time>/checkpoints/best.ckpt out_dir=outputs/diag_x
#   python diagnose.py estimator=oracle 'scenes=[house]' views_per_scene=2
#
# Writes contraction.json, samples.csv and contraction.png into out_dir and prints the tables.
defaults:
  - _self_
  - paths: default

ckpt: ${paths.root_dir}/outputs/train/checkpoints/best.ckpt   # for estimator=cnn (the one `dvc repro` trains)
estimator: cnn          # cnn | oracle (ground truth: ratio 0) | zero (no motion: ratio 1)
scenes: [house, kitchen, outdoor, office, objects, tabletop]
views_per_scene: 6      # desired views per scene; each gets 6 translations, 6 rotations and 1 mixed displacement
seed: 1                 # the diagnostic's own seed space, disjoint from evaluate.py's episodes
# the current views' lighting (the desired view keeps the scene's own): same | dim | bright | moved |
# tinted | mixed (view v gets dim, bright, moved, tinted in turn), as evaluate.py's episode.lighting
lighting: same
camera:                 # the benchmark's rendered camera (conf/evaluate.yaml)
  width: 160
  height: 120
  fovy_deg: 60.0
device: cpu
threads: 1              # torch.set_num_threads
out_dir: ${paths.root_dir}/outputs/diagnose
progress: true
# true: our errors show their full traceback too (same as VS_LIGHTNING_DEBUG=1)
debug: false

hydra:
  run:
    dir: ${out_dir}/.hydra_run
  output_subdir: null
  job:
    chdir: false
