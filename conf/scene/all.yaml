# Every held-out scene, one after the other, on identical episode seeds per scene.
# scenes: null runs every scene of the registry (vs_lightning.sim.vssd.BUILDERS: the five VSSD
# scenes and the CAD-asset table-top, in that order) that the robot has a view of (robot=quadrotor
# leaves out the table-top, whose views look down at it); or a subset, e.g.
#   python evaluate.py scene=all 'scene.scenes=[house,kitchen]'
# A new scene needs no entry here: docs/extending.md.
kind: all
name: all
scenes: null
