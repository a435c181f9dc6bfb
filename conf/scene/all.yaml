# All five VSSD scenes, one after the other, on identical episode seeds per scene.
kind: all
name: all
scenes: [house, kitchen, outdoor, office, objects]
