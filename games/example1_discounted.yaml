format: 1
name: example1_discounted
description: |
  Numerical Example 1's dynamics, discounted over an infinite horizon (gamma = 0.9).
  The kernels are those of the paper's Numerical Example 1 (Guan, Afshari and Tsiotras,
  "Zero-Sum Games between Large-Population Teams", arXiv 2303.12243), which are time invariant;
  its terminal reward mu(x2) is made a running reward and discounted: Blue maximizes
  sum_{t >= 0} 0.9**t mu_t(x2). The paper's conclusion names the discounted infinite horizon as
  future work: the coordinators' values are stationary, J = r + gamma max-min J, and so are
  their policies.
horizon: infinite
discount: 0.9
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
reward: "mu[x2]"
solver:
  resolution: 200
