name: three_state_independent
description: >-
  Benchmark: 3 states and 3 actions per team, constant (mean-field independent) controllable kernels, a bilinear terminal reward. Random numbers, fixed seed.
horizon: 2
rho: 0.5
blue:
  states: [x1, x2, x3]
  actions: [u1, u2, u3]
  initial: {x1: 0.333333, x2: 0.333333, x3: 0.333334}
  kernel:
    x1:
      u1: {x1: 0.0590, x2: 0.6347, x3: 0.3063}
      u2: {x1: 0.7836, x2: 0.1373, x3: 0.0791}
      u3: {x1: 0.5601, x2: 0.0062, x3: 0.4337}
    x2:
      u1: {x1: 0.2438, x2: 0.0805, x3: 0.6757}
      u2: {x1: 0.1774, x2: 0.7252, x3: 0.0974}
      u3: {x1: 0.1689, x2: 0.1648, x3: 0.6663}
    x3:
      u1: {x1: 0.4060, x2: 0.1032, x3: 0.4908}
      u2: {x1: 0.1826, x2: 0.2885, x3: 0.5289}
      u3: {x1: 0.8158, x2: 0.1534, x3: 0.0308}
red:
  states: [y1, y2, y3]
  actions: [v1, v2, v3]
  initial: {y1: 0.333333, y2: 0.333333, y3: 0.333334}
  kernel:
    y1:
      v1: {y1: 0.3240, y2: 0.2680, y3: 0.4080}
      v2: {y1: 0.7683, y2: 0.1783, y3: 0.0534}
      v3: {y1: 0.5385, y2: 0.0309, y3: 0.4306}
    y2:
      v1: {y1: 0.2434, y2: 0.7138, y3: 0.0428}
      v2: {y1: 0.2910, y2: 0.1865, y3: 0.5225}
      v3: {y1: 0.6179, y2: 0.0719, y3: 0.3102}
    y3:
      v1: {y1: 0.0168, y2: 0.8607, y3: 0.1225}
      v2: {y1: 0.7490, y2: 0.2125, y3: 0.0385}
      v3: {y1: 0.1943, y2: 0.1704, y3: 0.6353}
reward:
  default: "0"
  2: "(-0.793)*mu[x1]*nu[y1] + (0.241)*mu[x1]*nu[y2] + (-1.896)*mu[x1]*nu[y3] + (1.396)*mu[x2]*nu[y1] + (0.638)*mu[x2]*nu[y2] + (-0.292)*mu[x2]*nu[y3] + (-0.312)*mu[x3]*nu[y1] + (0.304)*mu[x3]*nu[y2] + (-0.268)*mu[x3]*nu[y3]"
solver:
  resolution: 40
