# VSSD evaluation scene 'house' (held out from training: see src/vs_lightning/sim/vssd.py)
kind: vssd
name: house
