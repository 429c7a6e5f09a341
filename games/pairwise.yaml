format: 1
name: pairwise
description: |
  Paper, pairwise state-coupled dynamics (Huang et al. form) on a 3-node ring.
  Pairwise state-coupled game of Guan, Afshari and Tsiotras, "Zero-Sum Games between
  Large-Population Teams" (section "Connections to the dynamics in Huang et al." and appendix
  "Pairwise State-Coupled Mean-Field Team Games"), written out in the weakly-coupled form
  f(x'|x,u,mu,nu) = rho sum_z mu(z) f1(x'|x,u,z) + (1-rho) sum_y nu(y) f2(x'|x,u,y)
  (and g = rho sum_x mu(x) g1 + (1-rho) sum_w nu(w) g2). Choices made here: three nodes on a
  ring, u1/v1 stay, u2/v2 move to the next node (x1 -> x2 -> x3 -> x1); a team-mate at z herds:
  f1(.|x,u,z) = 0.8 at the target node + 0.2 at z (same for g2); an opponent at the target
  node blocks a move half of the time: f2(.|x,u2,y) = 0.5 target + 0.5 stay when y is the
  target's node, else the target (same for g1; staying is never blocked).
  Rewards r1 = r2 = (0, 0.5, 1) by node: r = rho sum mu r1 - (1-rho) sum nu r2.
horizon: 2
rho: 0.4
blue:
  states: [x1, x2, x3]
  actions: [u1, u2]
  initial: {x1: 0.6, x2: 0.4, x3: 0}
  kernel:
    x1:
      u1:
        x1: "rho*(mu[x1] + 0.8*mu[x2] + 0.8*mu[x3]) + (1-rho)*(nu[y1] + nu[y2] + nu[y3])"
        x2: "rho*(0.2*mu[x2])"
        x3: "rho*(0.2*mu[x3])"
      u2:
        x1: "rho*(0.2*mu[x1]) + (1-rho)*(0.5*nu[y2])"
        x2: "rho*(0.8*mu[x1] + mu[x2] + 0.8*mu[x3]) + (1-rho)*(nu[y1] + 0.5*nu[y2] + nu[y3])"
        x3: "rho*(0.2*mu[x3])"
    x2:
      u1:
        x1: "rho*(0.2*mu[x1])"
        x2: "rho*(0.8*mu[x1] + mu[x2] + 0.8*mu[x3]) + (1-rho)*(nu[y1] + nu[y2] + nu[y3])"
        x3: "rho*(0.2*mu[x3])"
      u2:
        x1: "rho*(0.2*mu[x1])"
        x2: "rho*(0.2*mu[x2]) + (1-rho)*(0.5*nu[y3])"
        x3: "rho*(0.8*mu[x1] + 0.8*mu[x2] + mu[x3]) + (1-rho)*(nu[y1] + nu[y2] + 0.5*nu[y3])"
    x3:
      u1:
        x1: "rho*(0.2*mu[x1])"
        x2: "rho*(0.2*mu[x2])"
        x3: "rho*(0.8*mu[x1] + 0.8*mu[x2] + mu[x3]) + (1-rho)*(nu[y1] + nu[y2] + nu[y3])"
      u2:
        x1: "rho*(mu[x1] + 0.8*mu[x2] + 0.8*mu[x3]) + (1-rho)*(0.5*nu[y1] + nu[y2] + nu[y3])"
        x2: "rho*(0.2*mu[x2])"
        x3: "rho*(0.2*mu[x3]) + (1-rho)*(0.5*nu[y1])"
red:
  states: [y1, y2, y3]
  actions: [v1, v2]
  initial: {y1: 0.2, y2: 0.3, y3: 0.5}
  kernel:
    y1:
      v1:
        y1: "rho*(mu[x1] + mu[x2] + mu[x3]) + (1-rho)*(nu[y1] + 0.8*nu[y2] + 0.8*nu[y3])"
        y2: "(1-rho)*(0.2*nu[y2])"
        y3: "(1-rho)*(0.2*nu[y3])"
      v2:
        y1: "rho*(0.5*mu[x2]) + (1-rho)*(0.2*nu[y1])"
        y2: "rho*(mu[x1] + 0.5*mu[x2] + mu[x3]) + (1-rho)*(0.8*nu[y1] + nu[y2] + 0.8*nu[y3])"
        y3: "(1-rho)*(0.2*nu[y3])"
    y2:
      v1:
        y1: "(1-rho)*(0.2*nu[y1])"
        y2: "rho*(mu[x1] + mu[x2] + mu[x3]) + (1-rho)*(0.8*nu[y1] + nu[y2] + 0.8*nu[y3])"
        y3: "(1-rho)*(0.2*nu[y3])"
      v2:
        y1: "(1-rho)*(0.2*nu[y1])"
        y2: "rho*(0.5*mu[x3]) + (1-rho)*(0.2*nu[y2])"
        y3: "rho*(mu[x1] + mu[x2] + 0.5*mu[x3]) + (1-rho)*(0.8*nu[y1] + 0.8*nu[y2] + nu[y3])"
    y3:
      v1:
        y1: "(1-rho)*(0.2*nu[y1])"
        y2: "(1-rho)*(0.2*nu[y2])"
        y3: "rho*(mu[x1] + mu[x2] + mu[x3]) + (1-rho)*(0.8*nu[y1] + 0.8*nu[y2] + nu[y3])"
      v2:
        y1: "rho*(0.5*mu[x1] + mu[x2] + mu[x3]) + (1-rho)*(nu[y1] + 0.8*nu[y2] + 0.8*nu[y3])"
        y2: "(1-rho)*(0.2*nu[y2])"
        y3: "rho*(0.5*mu[x1]) + (1-rho)*(0.2*nu[y3])"
reward: "rho*(0.5*mu[x2] + mu[x3]) - (1-rho)*(0.5*nu[y2] + nu[y3])"
solver:
  resolution: 20
