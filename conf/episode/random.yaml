# Random episodes of the chosen tier (easy / medium / hard), fixed by seed.
name: random
# the current views' lighting; the desired view is always rendered under the scene's own lights:
# same | dim (×0.6) | bright (×1.5) | moved (lamps moved 2.1 m, sun/cones turned 60°) | tinted (warm) |
# mixed (episode i: dim, bright, moved, tinted in turn) — see vs_lightning.servo.episodes.LIGHTING
lighting: same
