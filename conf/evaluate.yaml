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
# An ad-hoc run writes below outputs/runs/evaluate/; the DVC pipeline passes its own out_dir
# (outputs/evaluate/<run>), so a user's run never touches the pipeline's outputs.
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
out_dir: ${paths.log_dir}/runs/evaluate/${scene.name}_${controller.name}_${tier}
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
  help:
    app_name: evaluate.py
    template: |-
      evaluate.py: the servo benchmark. Servo a camera from displaced start poses back to a
      desired view, in held-out rendered scenes, with one controller or several on identical
      episodes; then draw the figures. Protocol: docs/benchmark.md.

      Usage: python evaluate.py [key=value ...]

      Main options
        scene=vssd/house          vssd/{house,kitchen,outdoor,office,objects}, cad/tabletop,
                                  all (every held-out scene; a subset: scene.scenes=[house,kitchen]),
                                  mesh (scene.path=FILE: a user's OBJ/GLB/glTF/PLY/STL/OFF file)
        controller=cnn            cnn (the network: images only), oracle, pnp, photometric, flow_ibvs,
                                  all (every controller; a subset: controller.names=[cnn,pnp]);
                                  their settings as controller.KEY=VALUE (conf/controller/)
        controller.ckpt=auto      the CNN's weights: auto (the pipeline's, else the shipped model),
                                  shipped, or a checkpoint file
        tier=medium               easy | medium | hard displacement sizes
        episodes=10  seed=0       episodes per scene; the seed fixes them
        episode=random            random | paper_house (the paper's House case, scene=vssd/house)
        episode.lighting=same     same | dim | bright | moved | tinted | mixed (current views relit)
        robot=free_flyer          free_flyer | quadrotor (a level camera, 4 DOF)
        max_iterations=200        camera.width=160 camera.height=120
        out_dir=DIR               default outputs/runs/evaluate/SCENE_CONTROLLER_TIER; a rerun
                                  skips finished episodes (restart_stale=true reruns stale ones)
        outputs.video=true  outputs.plot_episodes=3  progress=true  debug=false

      Writes into out_dir: episodes.csv, metrics.json, cache/, plots/, images/,
      qualitative_grid.png, episode.mp4.
      The composed config: --cfg job.  Hydra's own flags: --hydra-help.
