# Servo in or around any mesh file (OBJ + MTL textures, GLB / glTF, PLY, STL, OFF):
#   python evaluate.py scene=mesh scene.path=/path/to/model.glb
#   python evaluate.py scene=mesh scene.path=yard.obj scene.framing=environment
# See vs_lightning/sim/mesh_scene.py: object framing scales tier translations with the framing
# distance (tier_scale in metrics); environment framing keeps metric tiers at eye height.
kind: mesh
name: mesh
path: ???
scale: 1.0            # file units → metres
framing: auto         # auto | object | environment (auto: environment when wider than 8 m)
up: auto              # auto | y | z  (auto: y for glTF/GLB as the spec says; otherwise the axis most flat surface faces)
