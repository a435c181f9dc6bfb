# The paper's controller: PBVS driven by the network's T_c_cs (images only). Every setting and its
# default is vs_lightning.servo.cnn.settings.CNNSettings (registered as controller/cnn_settings):
# ckpt, backend, gain, the stop rule, photometric (the direct refinement), tracking (near the goal
# the refinement alone on most steps), keyframe_depth (the depth from the loop's own baseline).
# docs/model.md#the-pipeline describes each stage; override any as controller.FIELD=VALUE or
# controller.GROUP.FIELD=VALUE (e.g. controller.photometric.iterations=0).
defaults:
  - cnn_settings
  - _self_

# ckpt=auto runs this checkpoint (the one `dvc repro` trains) when it exists, else the shipped model
pipeline_ckpt: ${paths.root_dir}/outputs/train/checkpoints/best.ckpt
