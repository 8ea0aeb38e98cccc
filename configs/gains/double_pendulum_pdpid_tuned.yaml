# tuned by `tuner tune configs/double_pendulum_pdpid.yaml` (cmaes, seed 1, 512 simulations, about 5 s on the compiled backend), its stability screen covering the spec's stability.variations at Q = 0.2 m: stable on all five plants; configs/double_pendulum_flc.yaml compares with these
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  wheelL.kp: 236.18013756535152
  wheelL.ki: 0.0
  wheelL.kd: 38.4326836054274
  wheelR.kp: 240.15150841930972
  wheelR.ki: 0.0
  wheelR.kd: 3.596752302057155
  theta1.kp: 92.5494276707708
  theta1.ki: 0.0
  theta1.kd: 89.46237008854604
  theta2.kp: -169.66500237505483
  theta2.ki: -325.41477462017133
  theta2.kd: -16.958843184779226
  payload.kp: 4553.995884418173
  payload.ki: 0.0
  payload.kd: 1554.863541292432
  mix.TL.wheelL: 1.0
  mix.TL.theta1: 1.0
  mix.TL.theta2: -17.238529833452084
  mix.TR.wheelR: 1.0
  mix.TR.theta1: 1.0
  mix.TR.theta2: -27.6502731103474
  mix.TM.theta2: 1.0
  mix.Fa.payload: 1.0
