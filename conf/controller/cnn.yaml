# The paper's controller: PBVS driven by the network's T_c_cs (images only).
_target_: vs_lightning.servo.controllers.CNNController
name: cnn
# auto: the checkpoint `dvc repro` trains (pipeline_ckpt) when it exists, else the model shipped in
# vs_lightning/weights (cpu_long; MODEL_CARD.md); shipped: always that one; or any .ckpt path
ckpt: auto
pipeline_ckpt: ${paths.root_dir}/outputs/train/checkpoints/best.ckpt
gain: 0.25
# onnx: ONNX Runtime, desired image encoded once per episode (fast); torch: the eager network (any device);
# onnx_int8: the ONNX graphs with int8 convolutions (calibrated once per checkpoint; docs/model.md)
backend: onnx
device: cpu
# stop when the estimate says < 1 mm and < 0.3° for 8 iterations in a row. Chosen on CNN runs in
# training-family scenes, never the benchmark's (benchmarks/stop_rule_study.py, docs/model.md): the
# estimate underestimates translation (gain ≈ 0.65), so the former 4 mm ×3 stopped runs with ≈ 1 cm
# left (precise 47 %, median 10.6 mm there) where the loop, left to go on, reaches ≈ 1 mm
stop_translation_m: 0.001
stop_rotation_deg: 0.3
stop_patience: 8
max_step_m: 0.05
max_step_deg: 5.0
threads: 1
# direct (photometric) refinement of each estimate on the two images, with the network's own focal,
# inverse depth and confidence (vs_lightning.models.direct; docs/model.md round 12): Gauss–Newton on
# locally contrast-normalised intensities from the network's estimate. Chosen on the diagnostic and
# training-family servo runs (benchmarks/selection_probes.py --photometric 5), never the benchmark's
# episodes. Every backend; the rigid network only (another says it is not applied); iterations 0 = off
photometric:
  iterations: 5
  mode: pose            # pose: ξ itself on the images; flow: the flow cell by cell, then the network's solve
  sigma_px: 3.0         # the local contrast normalisation's window (a change of light is not a motion)
  huber: 0.5
  min_gradient: 0.5     # pixels below this fraction of the mean gradient are left out
  max_pixels: 4000      # of the rest, the strongest gradients
  border_px: 2
  window_px: 2.0        # mode=flow: the Lucas–Kanade window
  each_row: false       # true: refine both image orders, then average (twice the cost)
# near the goal, the network every N-th iteration only and the refinement alone in between (from the
# last estimate, with the last network run's depth and confidence: the camera moves a fraction of a
# pixel per step there). 1: the network at every iteration. Needs photometric on (mode=pose). Chosen
# on training-family servo runs (benchmarks/selection_probes.py --network-every N; docs/model.md
# round 13): 3 and 5 as precise as 1, 5 the cheapest; within 50 mm (round 15: --within-mm 50, two
# seeds of the changed-light probes) as precise as within 20, ≈ 2 ms less per iteration
tracking:
  network_every: 5
  within_mm: 50.0       # tracked steps only while the last estimate is this close to the goal ...
  within_deg: 2.0       # ... in both
  predict: false        # true: a tracked step starts from the last estimate moved by the commanded twist
# the estimated translation's scale fitted on the loop's own commanded steps and divided out
# (vs_lightning.servo.motion_scale: t̂_prev − R_M t̂ = s·t_M per step; docs/model.md round 15: not
# adopted, the probes gained nothing)
motion_scale:
  enabled: false
  memory: 0.9           # the previous steps' weight after one more iteration
  min_step_mm: 0.5      # shorter steps carry no evidence (near the goal the noise is larger)
  min_evidence_mm: 10.0 # √|Σ step·(step before)| needed before the scale is used (1 until then)
  bounds: [0.3, 3.0]
# the network's inverse depths (of the current and the desired image) rescaled by a frame the loop
# kept baseline_mm back along its path, the motion between the two from the robot's odometry
# (vs_lightning.servo.keyframe_depth; docs/model.md round 16). Chosen on the diagnostic's views
# (benchmarks/baseline_depth.py, diagnose.py keyframe_mm=20|30|40, both methods) and confirmed on the
# training-family probes (benchmarks/selection_probes.py --set keyframe_depth.enabled=true: 183 / 165
# of 184 runs against 179 / 158 without), never the benchmark's episodes. Round 17 (docs/model.md):
# clip 4 (3 left the views whose depth is off by ≈ 3× unmeasured) and the measurement's own 6,000
# pixels — the diagnostic's p90 at 5 mm 1.05 → 0.66; the probes tied (181 / 164 of 184 against
# 183 / 165; 2 × 40 fresh runs 79 / 69 against 77 / 70)
keyframe_depth:
  enabled: true
  method: photometric       # photometric: per image block, the scale whose warp into the keyframe matches best;
                            # flow: the matcher's flow to the keyframe triangulated, per cell (one matcher run)
  baseline_mm: 30.0         # a kept frame is used once the camera is this far from it
  spacing_mm: 5.0           # a network run's frame is kept this far from the last kept one
  refresh_mm: 5.0           # the depth is measured again after this much motion (or a new keyframe)
  blocks: [3, 4]            # photometric: image blocks (rows, columns), each with its own scale
  min_sensitivity_px: 0.5   # flow: cells whose flow moves less than this per 1/m: the view's scale
  clip: 4.0                 # the ratio to the network's depth held to [1/clip, clip]
  max_pixels: 6000          # photometric: the measurement's pixels (strongest gradients; null: the refinement's)
  desired: true             # the desired image's inverse depth rescaled too (where its flow lands in the current image)
