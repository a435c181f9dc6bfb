# Estimator contraction diagnostic (a fast proxy for servo success; see
# src/vs_lightning/servo/contraction.py). Per displacement size, on held-out views of the
# evaluation scenes: error ratio |estimate − truth| / |truth| (0 = oracle, 1 = no motion).
#
#   python diagnose.py                                          # the pipeline's CNN checkpoint
#   python diagnose.py ckpt=shipped out_dir=outputs/diag_x
#   python diagnose.py estimator=oracle 'scenes=[house]' views_per_scene=2
#
# Writes contraction.json, samples.csv and contraction.png into out_dir and prints the tables.
# An ad-hoc run writes below outputs/runs/diagnose/<time>; the DVC pipeline passes its own
# out_dir (outputs/diagnose).
defaults:
  - /cnn/photometric@photometric        # the settings and defaults of controller.photometric ...
  - /cnn/keyframe_depth@keyframe_depth  # ... and controller.keyframe_depth (vs_lightning.servo.cnn.settings)
  - _self_
  - paths: default

ckpt: ${paths.root_dir}/outputs/train/checkpoints/best.ckpt   # for estimator=cnn (the one `dvc repro` trains)
estimator: cnn          # cnn | oracle (ground truth: ratio 0) | zero (no motion: ratio 1)
# null: every held-out scene (the scene registry, vs_lightning.sim.vssd.BUILDERS: what
# evaluate.py scene=all runs); or a subset, e.g. [house,kitchen]
scenes: null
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
# torch: the eager network (device above); onnx: the servo loop's ONNX graphs; onnx_int8: those with
# int8 convolutions (controller.backend=onnx_int8; calibrated once per checkpoint, docs/model.md#the-network-stage-1)
backend: torch
# the direct (photometric) refinement of each estimate: controller.photometric's settings and
# defaults (vs_lightning.models.direct.DirectRefiner), off here (0: the network's own estimate);
# `photometric.iterations=5` measures the servo loop's estimator
photometric:
  iterations: 0
# > 0: the servo loop's keyframe depth too (controller.keyframe_depth): every translated, mixed and
# goal pair also gets a frame this far from the current camera, in a random direction (its own
# seed), with its pose as the loop's odometry would know it; 0: single pairs
keyframe_mm: 0
# keyframe_depth.*: controller.keyframe_depth's other settings, for keyframe_mm > 0 (e.g. keyframe_depth.clip=3)
threads: 1              # torch.set_num_threads
out_dir: ${paths.log_dir}/runs/diagnose/${now:%Y-%m-%d_%H-%M-%S}
progress: true
# true: our errors show their full traceback too (same as VS_LIGHTNING_DEBUG=1)
debug: false

hydra:
  run:
    dir: ${out_dir}/.hydra_run
  output_subdir: null
  job:
    chdir: false
  help:
    app_name: diagnose.py
    template: |-
      diagnose.py: the estimator contraction diagnostic. Displaces held-out desired views by pure
      translations (5-200 mm), pure rotations (0.25-10 deg) and medium-tier mixed motions, and
      prints per size the error ratio |estimate - truth| / |truth| (below 1: the servo shrinks
      the error there), the gain along the truth and the spurious motion. docs/model.md#choosing-a-network-the-contraction-diagnostic-and-the-probes.

      Usage: python diagnose.py [key=value ...]

      Main options
        ckpt=PATH                 the network: a checkpoint file, or shipped (the shipped model);
                                  default the pipeline's outputs/train/checkpoints/best.ckpt
        estimator=cnn             cnn | oracle (ground truth: ratio 0) | zero (no motion: ratio 1)
        scenes=null               null: every held-out scene; or a subset, e.g. [house,kitchen]
        views_per_scene=6         desired views per scene (each: 6 translations, 6 rotations, 1 mixed)
        seed=1                    its own seed space, never the benchmark's episodes
        lighting=same             same | dim | bright | moved | tinted | mixed (current views relit)
        camera.width=160 camera.height=120   device=cpu  threads=1
        backend=torch             torch | onnx | onnx_int8 (the servo loop's graphs, float or int8)
        photometric.iterations=0  the direct refinement (5: the servo loop's estimator)
        keyframe_mm=0             > 0: a keyframe this far away per pair (the loop's keyframe depth)
        out_dir=DIR               default outputs/runs/diagnose/TIME
        progress=true  debug=false

      Writes into out_dir: contraction.json, samples.csv, contraction.png.
      The composed config: --cfg job.  Hydra's own flags: --hydra-help.
