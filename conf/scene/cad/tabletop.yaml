# A table-top scene built from real textured CAD assets shipped by the pybullet package
# (pybullet_data, zlib licence): table, tray, Jenga blocks, duck, soccer ball, checker floor.
# See src/vs_lightning/sim/cad_scene.py.  python evaluate.py scene=cad/tabletop
kind: cad
name: tabletop
