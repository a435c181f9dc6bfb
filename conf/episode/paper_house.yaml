# The paper's House case: Δr = [91.4 mm, 92.3 mm, 36.7 mm, 8°, 10°, −5°] (initial camera in the
# desired camera frame; rotation = extrinsic x-y-z Euler angles) in scene=vssd/house.
name: paper_house
# the current views' lighting; the desired view is always rendered under the scene's own lights:
# same | dim (×0.6) | bright (×1.5) | moved (lamps moved 2.1 m, sun/cones turned 60°) | tinted (warm) |
# mixed (episode i: dim, bright, moved, tinted in turn) — see vs_lightning.servo.episodes.LIGHTING
lighting: same
