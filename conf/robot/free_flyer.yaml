# 6-DOF free-flying camera: the camera-frame twist is integrated on SE(3).
name: free_flyer
