format: 1
name: two_kinds
description: |
  A Blue team of two kinds of agents, fast and slow, against the Red team of the paper's
  Numerical Example 1 (issue 18; the paper's Conclusion names heterogeneous sub-populations as
  future work). Blue's agents are 30% fast and 70% slow, each kind with its own two states
  (f1, f2 and s1, s2: "at node 1" and "at node 2") and its own policy. A fast agent moves as
  Example 1's Blue agents do; a slow agent is lazy: it keeps its state with probability 1/2 and
  otherwise moves as a fast agent would (its kernel is half the identity plus half the fast
  kernel). Both kinds and Red see Blue through the team's share at each node,
  m1 = 0.3 mu[f1] + 0.7 mu[s1] and m2 = 0.3 mu[f2] + 0.7 mu[s2] (each kind's mu sums to 1 on its
  own states), in the places where Example 1 has mu[x1] and mu[x2]; the reward is m2 at t = 2,
  Example 1's mu(x2) for the whole team. The kinds start at Example 1's mu0 = [0.96, 0.04].
  The defines read the shares by their names, share_blue_fast and share_blue_slow, so a sweep
  of the shares (--set blue.populations.fast.share=... with slow's) changes the dynamics too.
horizon: 2
rho: 0.6
define:
  m1: "share_blue_fast*mu[f1] + share_blue_slow*mu[s1]"
  m2: "share_blue_fast*mu[f2] + share_blue_slow*mu[s2]"
  adv1: "rho*m1 - (1-rho)*nu[y1]"
  adv2: "rho*m2 - (1-rho)*nu[y2]"
blue:
  populations:
    fast:
      share: 0.3
      states: [f1, f2]
      actions: [u1, u2]
      initial: {f1: 0.96, f2: 0.04}
      kernel:
        f1:
          u1: {f1: "0.5*(1 + adv1)", f2: "0.5*(1 - adv1)"}
          u2: {f1: "0.5*(1 - 0.3*adv1)", f2: "0.5*(1 + 0.3*adv1)"}
        f2:
          u1: {f1: "0.5*(1 - adv2)", f2: "0.5*(1 + adv2)"}
          u2: {f1: "0.5*(1 + 0.3*adv2)", f2: "0.5*(1 - 0.3*adv2)"}
    slow:
      share: 0.7
      states: [s1, s2]
      actions: [u1, u2]
      initial: {s1: 0.96, s2: 0.04}
      kernel:
        s1:
          u1: {s1: "0.5 + 0.25*(1 + adv1)", s2: "0.25*(1 - adv1)"}
          u2: {s1: "0.5 + 0.25*(1 - 0.3*adv1)", s2: "0.25*(1 + 0.3*adv1)"}
        s2:
          u1: {s1: "0.25*(1 - adv2)", s2: "0.5 + 0.25*(1 + adv2)"}
          u2: {s1: "0.25*(1 + 0.3*adv2)", s2: "0.5 + 0.25*(1 - 0.3*adv2)"}
red:
  states: [y1, y2]
  actions: [v1, v2]
  initial: {y1: 0.04, y2: 0.96}
  kernel:
    y1:
      v1:
        y1: "0.5*(1 + ((1-rho)*nu[y1] - rho*m1))"
        y2: "0.5*(1 - ((1-rho)*nu[y1] - rho*m1))"
      v2:
        y1: "0.5*(1 - 0.3*((1-rho)*nu[y1] - rho*m1))"
        y2: "0.5*(1 + 0.3*((1-rho)*nu[y1] - rho*m1))"
    y2:
      v1:
        y1: "0.5*(1 - ((1-rho)*nu[y2] - rho*m2))"
        y2: "0.5*(1 + ((1-rho)*nu[y2] - rho*m2))"
      v2:
        y1: "0.5*(1 + 0.3*((1-rho)*nu[y2] - rho*m2))"
        y2: "0.5*(1 - 0.3*((1-rho)*nu[y2] - rho*m2))"
reward:
  default: 0
  2: "m2"
solver:
  resolution: {blue: {fast: 40, slow: 40}, red: 100}
