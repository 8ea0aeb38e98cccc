# tuned by `tuner tune configs/double_pendulum_flc.yaml --skip-check` (cmaes, seed 1, 512 simulations, 28 s on the compiled backend), its stability screen covering the spec's stability.variations at Q = 0.2 m: stable on all five plants; configs/double_pendulum_pdpid.yaml compares with these
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  wheelL.e.spread: 0.5
  wheelL.de.spread: 0.5
  wheelL.ge: 0.22321501046744688
  wheelL.gde: 0.04449791369420934
  wheelL.gu: 1638.236405834434
  wheelR.e.spread: 0.5
  wheelR.de.spread: 0.5
  wheelR.ge: 0.22793358532614594
  wheelR.gde: 0.0035396339555337545
  wheelR.gu: 1826.5503037269532
  theta1.e.spread: 0.5
  theta1.de.spread: 0.5
  theta1.ge: 0.562795814825105
  theta1.gde: 0.3909116762269199
  theta1.gu: 242.5152612215125
  theta1.gi: 0.0
  theta2.e.spread: 0.5
  theta2.de.spread: 0.5
  theta2.ge: 0.7933117744813288
  theta2.gde: 0.06291347132039038
  theta2.gu: -343.1859787986375
  theta2.gi: -340.3483054357073
  payload.e.spread: 0.5
  payload.de.spread: 0.5
  payload.ge: 2.3469138079576495
  payload.gde: 0.7261729294121886
  payload.gu: 2772.0866660654146
  mix.TL.wheelL: 1.0
  mix.TL.theta1: 1.0
  mix.TL.theta2: -14.107226067938527
  mix.TR.wheelR: 1.0
  mix.TR.theta1: 1.0
  mix.TR.theta2: -29.654802822294368
  mix.TM.theta2: 1.0
  mix.Fa.payload: 1.0
