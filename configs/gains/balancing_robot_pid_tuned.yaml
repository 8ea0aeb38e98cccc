# Tuned by `tuner tune configs/balancing_robot_pid.yaml` (cmaes, seed 1, 3000 simulations); shipped so other reports can compare against it.
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  position.kp: -15.116820195502065
  position.ki: 0.4062690480070872
  position.kd: -40.81620356895141
  tilt.kp: -415.59375783240387
  tilt.ki: 50.72859626675407
  tilt.kd: -29.259924204541534
  mix.VL.position: 1.0
  mix.VL.tilt: 1.0
  mix.VR.position: 1.0
  mix.VR.tilt: 1.0
