# Tuned by `tuner tune configs/balancing_robot_pid.yaml` (cmaes, seed 1, 3000 simulations); shipped so other reports can compare against it.
# It meets all 16 constraints and is stable on the linearisation (`tuner linearise
# configs/balancing_robot_pid.yaml --gains configs/gains/balancing_robot_pid_tuned.yaml`).
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  position.kp: -30.235347653546967
  position.ki: -0.42571076180200684
  position.kd: -49.979273982580565
  tilt.kp: -240.70278149754375
  tilt.ki: -5.76348212774667
  tilt.kd: -13.861573364024494
  mix.VL.position: 1.0
  mix.VL.tilt: 1.0
  mix.VR.position: 1.0
  mix.VR.tilt: 1.0
