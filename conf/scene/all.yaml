# The five VSSD scenes and the CAD-asset table-top (scene=cad/tabletop), one after the other,
# on identical episode seeds per scene.
kind: all
name: all
scenes: [house, kitchen, outdoor, office, objects, tabletop]
