# yaml-language-server: $schema=../tuner.schema.json
name: linear_third_order_envelope
description: >
  The linear process G(s) = 1/(s+1)^3 of linear_third_order_pid, |u| <= 5, its unit
  reference step held in a response envelope instead of step-response metrics: at most
  1.1 until 7 s and 1.02 after, at least 0.9 from 2.5 s and 0.98 after 7 s (so an
  overshoot of at most 10 %, a rise to 90 % within 2.5 s and the 2 % band from 7 s),
  and the input never at its limit. The cost is the ITAE and a little effort.
seed: 1
plant:
  id: linear
  transfer_function: {numerator: [1], denominator: [1, 3, 3, 1], input: u, output: y}
  input_limits: {u: [-5, 5]}
simulation:
  dt: 0.01
controller:
  dt: 0.01
  loops:
    - name: pid
      measure: y
      kp: {bounds: [0, 10]}
      ki: {bounds: [0, 5]}
      kd: {bounds: [0, 10]}
      derivative_filter: 0.05
      derivative_on: measurement
  mixing:
    u: {pid: 1}
scenarios:
  - name: step
    duration: 15
    references:
      y: {type: step, at: 0, value: 1.0}
    specs:
      y:
        envelope:
          upper: [[0, 1.1], [7, 1.1], [7, 1.02], [15, 1.02]]
          lower: [[2.5, 0.9], [7, 0.9], [7, 0.98], [15, 0.98]]
      u: {saturation_time: 0}      # never at the limit: the loop stays linear
objective:
  cost:
    - {metric: itae, signal: y}
    - {metric: effort, signal: u, weight: 0.001}
optimiser:
  name: cmaes
  budget: 1000
  options: {popsize: 32}
