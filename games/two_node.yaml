format: 1
name: two_node
description: |
  Paper, two-node example of section "Examples" (rows the paper omits completed here).
  The two-node example of Guan, Afshari and Tsiotras, "Zero-Sum Games between Large-Population
  Teams" (section "Examples"): u1/v1 stay, u2/v2 move to the other node; Blue wants to be at
  node 2, reward mu(x2). The paper gives only Blue's row at x1 under u2; the rest is completed
  here: u1 and v1 stay surely, Blue's x2/u2 row mirrors x1/u2 with the advantage at node 2, and
  Red's v2 rows mirror Blue's with Red's advantage (1-rho) nu(y) - rho mu(x) at its node.
  With both Blue agents using u2 at mu = [1, 0], nu = [0.5, 0.5], a Blue agent moves w.p. 0.625.
horizon: 1
rho: 0.5
blue:
  states: [x1, x2]
  actions: [u1, u2]
  initial: {x1: 1, x2: 0}
  kernel:
    x1:
      u1: {x1: 1}
      u2:
        x1: "0.5*(1 - (rho*mu[x1] - (1-rho)*nu[y1]))"
        x2: "0.5*(1 + (rho*mu[x1] - (1-rho)*nu[y1]))"
    x2:
      u1: {x2: 1}
      u2:
        x2: "0.5*(1 - (rho*mu[x2] - (1-rho)*nu[y2]))"
        x1: "0.5*(1 + (rho*mu[x2] - (1-rho)*nu[y2]))"
red:
  states: [y1, y2]
  actions: [v1, v2]
  initial: {y1: 0.5, y2: 0.5}
  kernel:
    y1:
      v1: {y1: 1}
      v2:
        y1: "0.5*(1 - ((1-rho)*nu[y1] - rho*mu[x1]))"
        y2: "0.5*(1 + ((1-rho)*nu[y1] - rho*mu[x1]))"
    y2:
      v1: {y2: 1}
      v2:
        y2: "0.5*(1 - ((1-rho)*nu[y2] - rho*mu[x2]))"
        y1: "0.5*(1 + ((1-rho)*nu[y2] - rho*mu[x2]))"
reward: "mu[x2]"
solver:
  resolution: 100
