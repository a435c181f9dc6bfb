# 4-DOF quadrotor with a forward camera (vx, vy, vz, yaw rate; roll/pitch held level), as the
# paper's Bebop run. Episodes are levelled and perturbed by yaw only, so the goal is reachable.
name: quadrotor
