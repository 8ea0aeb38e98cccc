# Tuned by `tuner tune configs/linear_third_order_pid.yaml` (cmaes, seed 1, 1000 simulations); shipped so tests/test_user_plants.py can check it against python-control.
# Loops compute u = kp e + ki integral(e) + kd de/dt with e = r - y;
# mix.<input>.<loop> is the weight of a loop's output in a plant input.
gains:
  pid.kp: 4.925675801979522
  pid.ki: 0.9493262189668665
  pid.kd: 3.5731307249005844
  mix.u.pid: 1.0
