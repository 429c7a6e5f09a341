format: 1
name: discontinuous
description: |
  Paper, appendix "Discontinuous Reward Example": finite teams cannot attain the reward.
  The discontinuous-reward example of Guan, Afshari and Tsiotras, "Zero-Sum Games between
  Large-Population Teams" (appendix "Discontinuous Reward Example"), with the paper's slip fixed
  (f(x2 | x1, u2) = 1; target (1/sqrt 3, 1 - 1/sqrt 3)). Deterministic Blue moves: at x1, u1 stays
  and u2 goes to x2; at x2, u3 stays and u4 goes to x1. Red has one state and one action. The
  reward at t = 1 is the indicator of mu = (1/sqrt 3, 1 - 1/sqrt 3), written with where(). The
  coordinator can reach that mean field from any mu0, so the infinite-population value is 1;
  but a finite team's empirical distribution is rational and never equals 1/sqrt 3, so every
  finite game has value 0 (and so has every grid k/R the solver uses): the reward's
  discontinuity breaks the O(1/sqrt N) guarantee.
horizon: 1
rho: 0.5
blue:
  states: [x1, x2]
  actions: [u1, u2, u3, u4]
  initial: {x1: 0.5, x2: 0.5}
  kernel:
    x1: {u1: {x1: 1}, u2: {x2: 1}}
    x2: {u3: {x2: 1}, u4: {x1: 1}}
red:
  states: [y1]
  actions: [v1]
  initial: {y1: 1}
  kernel:
    y1: {v1: {y1: 1}}
reward:
  0: 0
  1: "where(mu[x1] == 1/sqrt(3), 1, 0)"
solver:
  resolution: 200
