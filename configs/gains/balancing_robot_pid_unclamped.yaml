# Tuned by `tuner tune configs/balancing_robot_pid.yaml` (cmaes, seed 1, 3000 simulations)
# before the position loop's output was clamped at 3 V. Without the clamp it meets all 16
# constraints but is not stable on the linearisation: the positive position integral
# leaves a slow growing mode (s = +0.029/s; `tuner linearise
# configs/balancing_robot_pid.yaml --gains configs/gains/balancing_robot_pid_unclamped.yaml`,
# the clamp is inactive at rest). Kept as the example of a design that 10 s scenarios pass.
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  position.kp: -17.08903582325327
  position.ki: 0.5315501871951938
  position.kd: -42.20494909881719
  tilt.kp: -499.55158158081207
  tilt.ki: 26.175284844785466
  tilt.kd: -32.675234498980274
  mix.VL.position: 1.0
  mix.VL.tilt: 1.0
  mix.VR.position: 1.0
  mix.VR.tilt: 1.0
