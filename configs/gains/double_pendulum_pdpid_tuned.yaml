# tuned by `tuner tune configs/double_pendulum_pdpid.yaml --skip-check` (cmaes, seed 1, 512 simulations, 5.6 s on the compiled backend), its stability screen covering the spec's stability.variations at Q = 0.2 m: stable on all five plants; configs/double_pendulum_flc.yaml compares with these
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  wheelL.kp: 192.6303686154397
  wheelL.ki: 0.0
  wheelL.kd: 45.662280662336485
  wheelR.kp: 224.14047021602926
  wheelR.ki: 0.0
  wheelR.kd: 53.16331402015257
  theta1.kp: -6.9956879598894375
  theta1.ki: 0.0
  theta1.kd: 114.53905989961987
  theta2.kp: -315.7317352717771
  theta2.ki: -527.1128299980007
  theta2.kd: -40.32293712926631
  payload.kp: 3236.7022023071554
  payload.ki: 0.0
  payload.kd: 1210.7066755553342
  mix.TL.wheelL: 1.0
  mix.TL.theta1: 1.0
  mix.TL.theta2: -10.797834430232044
  mix.TR.wheelR: 1.0
  mix.TR.theta1: 1.0
  mix.TR.theta2: -15.532000054271656
  mix.TM.theta2: 1.0
  mix.Fa.payload: 1.0
