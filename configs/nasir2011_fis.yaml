# yaml-language-server: $schema=../tuner.schema.json
name: nasir2011_fis
description: >
  configs/nasir2011_flc.yaml started from a MATLAB .fis file: each of the three
  PD-like loops (position x, tilt theta, yaw delta) takes its sets, rules and methods
  from configs/nasir2011_table2.fis, Nasir et al.'s Table II controller (7 evenly
  spaced triangular sets on e and delta-e, 35 rules, min/min/max/centroid) on
  unit ranges, and scales it by its own gains: the same controller, the same
  bounds and start values, so the same losses as nasir2011_flc. Only the scaling
  gains are tunable here.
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
      type: flc
      mode: pd
      measure: x
      from_fis: nasir2011_table2.fis
      ge: {bounds: [0.1, 10], log: true, initial: 1.0}
      gde: {bounds: [0.1, 10], log: true, initial: 0.75}
      gu: {bounds: [-60, 60], initial: -8}
    - name: tilt
      type: flc
      mode: pd
      measure: theta
      from_fis: nasir2011_table2.fis
      ge: {bounds: [1, 50], log: true, initial: 2.0}
      gde: {bounds: [0.05, 5], log: true, initial: 0.349}
      gu: {bounds: [-300, -10], log: true, initial: -31.5}
    - name: yaw
      type: flc
      mode: pd
      measure: delta
      from_fis: nasir2011_table2.fis
      ge: 1.0
      gde: 0.5
      gu: -1.0
  mixing:                    # the paper sums all three FLCs into both motors
    VL: {position: 1, tilt: 1, yaw: 1}
    VR: {position: 1, tilt: 1, yaw: 1}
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
objective:
  margin: 0.03    # search with every bound tightened by 3 % so the design keeps slack
  cost:
    - {metric: itae, signal: x, weight: 1.0}
    - {metric: itae, signal: theta, weight: 1.0}
    - {metric: effort, signal: VL, weight: 0.001}
optimiser:
  name: cmaes
  budget: 3000
  options: {popsize: 32}
baseline:
  gains: gains/nasir2011_flc_baseline.yaml
  label: paper FLC (hand-set gains)
