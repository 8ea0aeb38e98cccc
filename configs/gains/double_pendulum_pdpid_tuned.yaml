# tuned by `tuner tune configs/double_pendulum_pdpid.yaml` (cmaes, seed 1, 512 simulations, 149 s); configs/double_pendulum_flc.yaml starts from these and compares with them
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  wheelL.kp: 222.11357139092547
  wheelL.ki: 0.0
  wheelL.kd: 32.523298561242996
  wheelR.kp: 275.176431611824
  wheelR.ki: 0.0
  wheelR.kd: 41.151245417701176
  theta1.kp: 45.75948978712472
  theta1.ki: 0.0
  theta1.kd: 86.20391068497202
  theta2.kp: -225.61653857455087
  theta2.ki: -389.16838604662485
  theta2.kd: -20.031144017950027
  payload.kp: 5796.5545816400945
  payload.ki: 0.0
  payload.kd: 1238.5401802532542
  mix.TL.wheelL: 1.0
  mix.TL.theta1: 1.0
  mix.TL.theta2: -12.361568124859069
  mix.TR.wheelR: 1.0
  mix.TR.theta1: 1.0
  mix.TR.theta2: -24.149846984894793
  mix.TM.theta2: 1.0
  mix.Fa.payload: 1.0
