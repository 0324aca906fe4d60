"""The simulator layer: pybullet scenes, the quadrotor and its controller, the depth camera, the worlds."""
