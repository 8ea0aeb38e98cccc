# yaml-language-server: $schema=../tuner.schema.json
name: linear_third_order_margins
description: >
  The PID of linear_third_order_pid.yaml on G(s) = 1/(s+1)^3 under the same time-domain
  specifications, and with classical robustness bounds on the sampled loop: phase margin
  >= 45 degrees, gain margin >= 6 dB and sensitivity peak Ms <= 1.6 (the loop stays
  within 1/1.6 = 0.625 of -1 at every frequency). The time-domain design alone reaches
  Ms = 1.73 (`tuner linearise` on configs/gains/linear_third_order_pid_tuned.yaml: phase
  margin 45.5 degrees, gain margin 18.1 dB), so the Ms bound is the one that binds. CMA-ES
  meets all 11 constraints in 1000 simulations (seed 1): Ms = 1.55, phase margin 54.4
  degrees at 1.38 rad/s, gain margin 20.7 dB, overshoot 4.8 %, settling in 3.6 s.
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
      y: {overshoot: 5, rise_time: 2.5, settling_time: 7, steady_state_error: 1}
      u: {saturation_time: 0}      # never at the limit: the loop stays linear
  - name: load
    duration: 20
    disturbances:
      d_u: {type: step, at: 1, value: 0.5}
    specs:
      y: {scale: 0.5, peak_error: 0.3, settling_time: 15, steady_state_error: 1}
frequency:
  pid:
    phase_margin: {min: 45}        # degrees
    gain_margin: {min: 6}          # dB
    sensitivity_peak: {max: 1.6}   # Ms = max |S(e^{jwT})|
objective:
  margin: 0.03
  cost:
    - {metric: itae, signal: y}
    - {metric: effort, signal: u, weight: 0.001}
optimiser:
  name: cmaes
  budget: 1000
  options: {popsize: 32}
baseline:
  gains: gains/linear_third_order_zn.yaml
  label: Ziegler-Nichols
