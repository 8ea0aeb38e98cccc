# tuned by `tuner tune configs/double_pendulum_pdpid.yaml` (cmaes, seed 1, 512 simulations, 152 s); the FLC config starts from these and compares with them
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  wheelL.kp: 197.16195692104338
  wheelL.ki: 0.0
  wheelL.kd: 15.936441109302109
  wheelR.kp: 238.84277096847472
  wheelR.ki: 0.0
  wheelR.kd: 27.17656908328857
  theta1.kp: 84.49289488232182
  theta1.ki: 0.0
  theta1.kd: 60.05445318473926
  theta2.kp: -245.8428333015147
  theta2.ki: -497.19469496254567
  theta2.kd: -27.25708740689656
  payload.kp: 4786.314108170858
  payload.ki: 0.0
  payload.kd: 1899.4249227363932
  mix.TL.wheelL: 1.0
  mix.TL.theta1: 1.0
  mix.TL.theta2: -9.625327683660402
  mix.TR.wheelR: 1.0
  mix.TR.theta1: 1.0
  mix.TR.theta2: -15.538257288649675
  mix.TM.theta2: 1.0
  mix.Fa.payload: 1.0
