# yaml-language-server: $schema=../tuner.schema.json
name: balancing_robot_pid_margins
description: >
  configs/balancing_robot_pid.yaml with classical margins on the tilt loop, broken at its
  output with the position loop closed, on the sampled linearisation at the upright rest
  state. The time-domain design alone (configs/gains/balancing_robot_pid_tuned.yaml) has,
  by `tuner linearise`, a tilt gain margin of 0.58 (4.7 dB: a gain reduction by 1.7
  destabilises it), a phase margin of 14.4 degrees at 24.9 rad/s and a disk margin of
  0.25, with Ms = 4.0. The tilt loop must cross over well above the body's unstable pole
  at 13.1 rad/s, where the derivative's fixed 0.02 s filter and the 10 ms sample-and-hold
  take about 35 degrees of phase; a first search asking for 30 degrees and Ms <= 2.5 ended
  at 21.3 degrees and Ms = 2.95 with every time-domain spec met. So the bounds are a gain
  margin of 6 dB either way (a factor of 2), a phase margin of 20 degrees and Ms <= 3.2,
  which the tuned design meets (7.3 dB, 20.9 degrees at 33.7 rad/s, Ms = 3.02).
seed: 1
plant:
  id: balancing-robot
  input_limits: {VL: [-20, 20], VR: [-20, 20]}
simulation:
  dt: 0.01
controller:
  dt: 0.01
  loops:
    - name: position
      measure: x
      kp: {bounds: [-50, 10]}
      ki: {bounds: [-5, 5]}
      kd: {bounds: [-50, 10]}
      derivative_filter: 0.02
      # the position PID's own output is clamped at 3 V (the sum of both loops at 20 V):
      # a far target then asks for a bounded lean, a near one for the full gain. Without
      # this clamp no linearly stable PID pair was found that meets every constraint
      # (README, Quick start)
      output_limits: [-3, 3]
    - name: tilt
      measure: theta
      kp: {bounds: [-500, -50]}
      ki: {bounds: [-100, 100]}
      kd: {bounds: [-60, 0]}
      derivative_filter: 0.02
  mixing:
    VL: {position: 1, tilt: 1}
    VR: {position: 1, tilt: 1}
scenarios:
  - name: recover
    duration: 10
    x0: {theta: 0.2}
    specs:
      theta: {overshoot: 10, rise_time: 5, settling_time: 10, steady_state_error: 2}
      x: {scale: 1.0, settling_time: 10, steady_state_error: 2}
      VL: {saturation_time: 1.0}   # no bang-bang: at the 20 V limit for at most 1 s
      VR: {saturation_time: 1.0}
  - name: step
    duration: 10
    references:
      x: {type: step, at: 0, value: 1.0}
    specs:
      x: {overshoot: 10, rise_time: 5, settling_time: 10, steady_state_error: 2}
      theta: {scale: 0.2, settling_time: 10, steady_state_error: 2}
      VL: {saturation_time: 1.0}
      VR: {saturation_time: 1.0}
frequency:                          # on the linearisation at stability.state (upright, at rest)
  tilt:
    gain_margin: {min: 6}           # dB: the loop gain may halve or double
    phase_margin: {min: 20}         # degrees, at the gain crossover
    sensitivity_peak: {max: 3.2}    # Ms = max |S|: the Nyquist curve keeps 1/3.2 from -1
objective:
  margin: 0.03    # search with every bound tightened by 3 % so the design keeps slack
  cost:
    - {metric: itae, signal: x, weight: 1.0}
    - {metric: itae, signal: theta, weight: 1.0}
    - {metric: effort, signal: VL, weight: 0.001}
  pareto:         # `tuner pareto`: the front of tracking error against voltage effort
    itae:
      - {metric: itae, signal: x}
      - {metric: itae, signal: theta}
    effort:
      - {metric: effort, signal: VL}
optimiser:
  name: cmaes
  budget: 3000
  options: {popsize: 64}
baselines:                  # settings of `tuner baseline` (see README, Baselines)
  report: [zn, relay, convex]   # designed after the search and set beside the paper's gains
  lqr:
    # the quadratic counterpart of the cost above: ISE of x and theta plus 0.001 x the
    # effort of each motor; delta is weighed only so that the uncontrolled heading is a
    # mode LQR must settle (from these scenarios' start it adds nothing to the bound)
    Q: {x: 1, theta: 1, delta: 1}
    R: {VL: 0.001, VR: 0.001}
baseline:
  gains: gains/nasir2011_paper.yaml
  label: paper (Ziegler-Nichols)
