# Servo around any mesh file (obj / glb / gltf), framed from its bounding box:
#   python evaluate.py scene=mesh scene.path=/path/to/model.glb
# Tier translations scale with the framing distance (scene.tier_scale in metrics).
kind: mesh
name: mesh
path: ???
scale: 1.0
