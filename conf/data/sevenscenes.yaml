# Microsoft 7-Scenes pairs, as in the paper: TrainSplit for training, TestSplit for
# validation; every frame paired with the frames at most 10 apart (~520k train pairs).
# Download and extract the scenes (chess/seq-01/frame-000000.color.png, ...) and set
#   data.root=/path/to/7scenes
_target_: vs_lightning.data.datamodule.PairDataModule
root: ???
scenes: [chess, fire, heads, office, pumpkin, redkitchen, stairs]  # or "all"
max_gap: 10
image_size: [384, 512]          # [H, W]: the paper's 512x384 input
batch_size: 40                  # per rank; the paper's batch
num_workers: 4
seed: ${oc.select:seed,0}       # the top-level seed when there is one
pairs_per_epoch: null           # null: all pairs each epoch; N: a fresh random N per epoch (all ranks together)
zero_motion_fraction: 0.0       # share of extra (i, i) identity pairs
shading_fraction: 0.0           # fraction of training images given random light pools and shadows (vs_lightning.data.shading)
jitter:                         # torchvision ColorJitter values, train only; 0 = off (the paper uses none)
  brightness: 0.0
  contrast: 0.0
  saturation: 0.0
  hue: 0.0
jitter_on: batch               # batch: jitter applied on the training device after transfer; loader: in the workers
frame_cache: null               # a folder: frames kept decoded + resized (.npy); epochs after the first skip PNG decoding
val_pairs: 2000                 # fixed seeded subset of the TestSplit pairs; null: all
val_batch_size: null            # null: batch_size
intrinsics:                     # 7-Scenes' Kinect (used by the classical baselines only)
  fx: 585.0
  fy: 585.0
  cx: 320.0
  cy: 240.0
  width: 640
  height: 480
drop_last: true
pin_memory: null                # null: when CUDA is available
return_depth: false
validate: false                 # true: decode every frame once first, one report of every bad file
