# Pairs from our synthetic renders (vs_lightning.data.render writes the 7-Scenes layout:
# ${paths.data_dir}/synthetic/train_scene_000/seq-01/frame-000000.color.png, ...,
# intrinsics.json per scene). CPU preset: small images.
_target_: vs_lightning.data.datamodule.PairDataModule
root: ${paths.data_dir}/synthetic
scenes: all                     # every scene folder under root (train_scene_000, train_scene_001, ...)
max_gap: 10
image_size: [96, 128]           # [H, W]; use [384, 512] for the paper's resolution
batch_size: 16
num_workers: 2
seed: ${oc.select:seed,0}
pairs_per_epoch: null
zero_motion_fraction: 0.0
shading_fraction: 0.0           # fraction of training images given random light pools and shadows (vs_lightning.data.shading)
jitter:                         # mild photometric jitter, train only (helps across rendered lighting)
  brightness: 0.2
  contrast: 0.2
  saturation: 0.2
  hue: 0.02
jitter_on: batch               # batch: jitter applied on the training device after transfer; loader: in the workers
frame_cache: null               # a folder: frames kept decoded + resized (.npy); epochs after the first skip PNG decoding
val_pairs: 1000
val_batch_size: null
intrinsics: null                # each scene's intrinsics.json is used; null: 7-Scenes defaults otherwise
drop_last: true
pin_memory: null
return_depth: false
validate: false                 # true: decode every frame once first, one report of every bad file
# a missing root is rendered first with params.yaml's render settings (what `dvc repro` renders)
render_if_missing: true
