# tuned by `tuner tune configs/double_pendulum_flc.yaml` (cmaes, seed 1, 512 simulations, 235 s); configs/double_pendulum_pdpid.yaml compares with these
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  wheelL.e.spread: 0.5
  wheelL.de.spread: 0.5
  wheelL.ge: 0.18547078663604502
  wheelL.gde: 0.03338236973307232
  wheelL.gu: 1582.48404922128
  wheelR.e.spread: 0.5
  wheelR.de.spread: 0.5
  wheelR.ge: 0.2883795349407295
  wheelR.gde: 0.03593620146548836
  wheelR.gu: 1530.4162132979222
  theta1.e.spread: 0.5
  theta1.de.spread: 0.5
  theta1.ge: 0.20378003405694
  theta1.gde: 0.4459858538906732
  theta1.gu: 280.7476346064833
  theta1.gi: 0.0
  theta2.e.spread: 0.5
  theta2.de.spread: 0.5
  theta2.ge: 1.02035954009157
  theta2.gde: 0.10180312197964947
  theta2.gu: -298.63052058531156
  theta2.gi: -380.31178823674463
  payload.e.spread: 0.5
  payload.de.spread: 0.5
  payload.ge: 2.4485159073522205
  payload.gde: 0.5120829789081
  payload.gu: 3128.3736327687575
  mix.TL.wheelL: 1.0
  mix.TL.theta1: 1.0
  mix.TL.theta2: -11.999497458547914
  mix.TR.wheelR: 1.0
  mix.TR.theta1: 1.0
  mix.TR.theta2: -24.877401779796273
  mix.TM.theta2: 1.0
  mix.Fa.payload: 1.0
