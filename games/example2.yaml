format: 1
name: example2
description: |
  Paper, Numerical Example 2: time-dependent Red kernel, terminal reward -nu(y1).
  Numerical Example 2 of Guan, Afshari and Tsiotras, "Zero-Sum Games between Large-Population
  Teams" (section "Numerical Example 2"), exactly as on docs/game-format.md: Blue moves freely
  (u1 stay, u2 switch); Red's kernel is time dependent and leaks from y2 to y1 at t = 1 the
  farther Blue is from (1/sqrt 2, 1 - 1/sqrt 2). Red (minimizer) wants to be at y1 at t = 2,
  reward -nu(y1). The paper's t = 1 line for g(y1 | y2, v2) repeats y2; it is read as y1 here.
horizon: 2
rho: 0.375
define:
  c: "1/sqrt(2)"
  leak: "min(5*((mu[x1] - c)**2 + (mu[x2] - (1 - c))**2), 1)"
blue:
  states: [x1, x2]
  actions: [u1, u2]          # u1 stay, u2 switch
  initial: {x1: 1.0, x2: 0.0}
  kernel:
    x1: {u1: {x1: 1}, u2: {x2: 1}}
    x2: {u1: {x2: 1}, u2: {x1: 1}}
red:
  states: [y1, y2]
  actions: [v1, v2]
  initial: {y1: 0.6, y2: 0.4}
  kernel:
    y1: {v1: {y1: 1}, v2: {y1: 1}}
    y2:
      v1: {y2: 1}
      v2: {y1: "where(t == 0, 0, leak)", y2: "where(t == 0, 1, 1 - leak)"}
reward:
  default: "0"
  2: "-nu[y1]"
solver:
  resolution: 100
