format: 1
name: example1
description: |
  Paper, Numerical Example 1: lower and upper coordinator values differ (0.5298 vs 0.5384).
  Numerical Example 1 of Guan, Afshari and Tsiotras, "Zero-Sum Games between Large-Population
  Teams" (section "Numerical Example 1"): a two-stage game with time-invariant kernels in which
  the lower and upper coordinator values differ (no Nash equilibrium). Kernels as written in the
  paper, with rho = N1/N as the name rho; only the terminal reward mu(x2) at t = 2 is non-zero.
  The paper reports lower 0.5298 and upper 0.5384 at mu0 = [0.96, 0.04], nu0 = [0.04, 0.96],
  computed with 500 bins per simplex.
horizon: 2
rho: 0.6
blue:
  states: [x1, x2]
  actions: [u1, u2]
  initial: {x1: 0.96, x2: 0.04}
  kernel:
    x1:
      u1:
        x1: "0.5*(1 + (rho*mu[x1] - (1-rho)*nu[y1]))"
        x2: "0.5*(1 - (rho*mu[x1] - (1-rho)*nu[y1]))"
      u2:
        x1: "0.5*(1 - 0.3*(rho*mu[x1] - (1-rho)*nu[y1]))"
        x2: "0.5*(1 + 0.3*(rho*mu[x1] - (1-rho)*nu[y1]))"
    x2:
      u1:
        x1: "0.5*(1 - (rho*mu[x2] - (1-rho)*nu[y2]))"
        x2: "0.5*(1 + (rho*mu[x2] - (1-rho)*nu[y2]))"
      u2:
        x1: "0.5*(1 + 0.3*(rho*mu[x2] - (1-rho)*nu[y2]))"
        x2: "0.5*(1 - 0.3*(rho*mu[x2] - (1-rho)*nu[y2]))"
red:
  states: [y1, y2]
  actions: [v1, v2]
  initial: {y1: 0.04, y2: 0.96}
  kernel:
    y1:
      v1:
        y1: "0.5*(1 + ((1-rho)*nu[y1] - rho*mu[x1]))"
        y2: "0.5*(1 - ((1-rho)*nu[y1] - rho*mu[x1]))"
      v2:
        y1: "0.5*(1 - 0.3*((1-rho)*nu[y1] - rho*mu[x1]))"
        y2: "0.5*(1 + 0.3*((1-rho)*nu[y1] - rho*mu[x1]))"
    y2:
      v1:
        y1: "0.5*(1 - ((1-rho)*nu[y2] - rho*mu[x2]))"
        y2: "0.5*(1 + ((1-rho)*nu[y2] - rho*mu[x2]))"
      v2:
        y1: "0.5*(1 + 0.3*((1-rho)*nu[y2] - rho*mu[x2]))"
        y2: "0.5*(1 - 0.3*((1-rho)*nu[y2] - rho*mu[x2]))"
reward:
  default: 0
  2: "mu[x2]"
solver:
  resolution: 500
