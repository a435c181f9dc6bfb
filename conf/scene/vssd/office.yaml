# VSSD evaluation scene 'office' (held out from training: see src/vs_lightning/sim/vssd.py)
kind: vssd
name: office
