# The paper's House case: Δr = [91.4 mm, 92.3 mm, 36.7 mm, 8°, 10°, −5°] (initial camera in the
# desired camera frame; rotation = extrinsic x-y-z Euler angles) in scene=vssd/house.
name: paper_house
