format: 1
name: battlefield
description: |
  A battlefield past the grid: 8 states per team (4 cells on a ring x alive/dead), attrition.
  Two teams of equal size (rho = 1/2) hold positions on a ring of 4 cells; an alive agent stays
  or moves to a neighbouring cell (cw: i -> i+1, ccw: i -> i-1, mod 4), and is destroyed where
  the other team is locally superior: at cell i a Blue agent dies with probability
  bk_i = clip(kill ((1 - rho) nu(a_i) - rho mu(a_i)), 0, 1) before it moves (Red's rk_i the
  same with the teams exchanged), and a dead agent stays dead where it fell (d_i). The reward,
  every step t = 0..T, is the alive mass of Blue minus that of Red (each weighted by its
  team's share): Blue wants to survive and destroy, Red the same. Like MF-MAPPO's battlefield
  grids (Jeloka, Guan, Tsiotras 2025, arXiv 2504.21164), judged here by certificates, not by
  reward alone: each team's simplex has 7 dimensions, so its grid at the file's resolution 10
  has 19,448 points, the joint grid 378 million, and `mftg solve` refuses it for memory (about
  1.7 TiB); `mftg certify` bounds a strategy by search and, at small N, exactly in the finite
  game (--n1/--n2).

  Closed form: the value from the initial pair is 0, in the coordinator game and in the finite
  game at every N1 = N2. With rho = 1/2 and kill = 2, bk_i = clip(nu(a_i) - mu(a_i), 0, 1): a
  team whose alive mass is all in one cell has mass 1 there, and no mass of the other team
  exceeds it, so it never loses an agent. Blue's a0 (cw) and a2 (ccw) both reach a1 in one
  step, and before that step no cell holds both teams, so nobody dies at t = 0: "a0 cw, a2 ccw,
  then stay" keeps every Blue agent alive, and the reward, Blue's alive mass 1/2 minus Red's
  (at most 1/2), is at least 0 at every t whatever Red does: the lower value is >= 0. Red's a1
  (ccw) and a3 (cw) both reach a0: "a1 ccw, a3 cw, then stay" keeps Red whole, every reward is
  at most 0, and the upper value is <= 0. As lower <= upper, both are 0. The same counting
  holds for the empirical mean fields of N1 = N2 agents (rho = N1/N = 1/2), so each of these
  strategies guarantees 0 exactly at every N as well. A strategy's certificates measure its
  distance from this value: Blue's guarantee is at most 0, Red's at least 0.
horizon: 4
rho: 0.5
define:
  kill: "2"
  bk0: "clip(kill*((1 - rho)*nu[a0] - rho*mu[a0]), 0, 1)"
  rk0: "clip(kill*(rho*mu[a0] - (1 - rho)*nu[a0]), 0, 1)"
  bk1: "clip(kill*((1 - rho)*nu[a1] - rho*mu[a1]), 0, 1)"
  rk1: "clip(kill*(rho*mu[a1] - (1 - rho)*nu[a1]), 0, 1)"
  bk2: "clip(kill*((1 - rho)*nu[a2] - rho*mu[a2]), 0, 1)"
  rk2: "clip(kill*(rho*mu[a2] - (1 - rho)*nu[a2]), 0, 1)"
  bk3: "clip(kill*((1 - rho)*nu[a3] - rho*mu[a3]), 0, 1)"
  rk3: "clip(kill*(rho*mu[a3] - (1 - rho)*nu[a3]), 0, 1)"
blue:
  states: [a0, a1, a2, a3, d0, d1, d2, d3]
  actions: [stay, cw, ccw]
  initial: {a0: 0.7, a2: 0.3}
  kernel:
    a0:
      stay: {a0: "1 - bk0", d0: "bk0"}
      cw: {a1: "1 - bk0", d0: "bk0"}
      ccw: {a3: "1 - bk0", d0: "bk0"}
    a1:
      stay: {a1: "1 - bk1", d1: "bk1"}
      cw: {a2: "1 - bk1", d1: "bk1"}
      ccw: {a0: "1 - bk1", d1: "bk1"}
    a2:
      stay: {a2: "1 - bk2", d2: "bk2"}
      cw: {a3: "1 - bk2", d2: "bk2"}
      ccw: {a1: "1 - bk2", d2: "bk2"}
    a3:
      stay: {a3: "1 - bk3", d3: "bk3"}
      cw: {a0: "1 - bk3", d3: "bk3"}
      ccw: {a2: "1 - bk3", d3: "bk3"}
    d0: {stay: {d0: 1}}
    d1: {stay: {d1: 1}}
    d2: {stay: {d2: 1}}
    d3: {stay: {d3: 1}}
red:
  states: [a0, a1, a2, a3, d0, d1, d2, d3]
  actions: [stay, cw, ccw]
  initial: {a1: 0.4, a3: 0.6}
  kernel:
    a0:
      stay: {a0: "1 - rk0", d0: "rk0"}
      cw: {a1: "1 - rk0", d0: "rk0"}
      ccw: {a3: "1 - rk0", d0: "rk0"}
    a1:
      stay: {a1: "1 - rk1", d1: "rk1"}
      cw: {a2: "1 - rk1", d1: "rk1"}
      ccw: {a0: "1 - rk1", d1: "rk1"}
    a2:
      stay: {a2: "1 - rk2", d2: "rk2"}
      cw: {a3: "1 - rk2", d2: "rk2"}
      ccw: {a1: "1 - rk2", d2: "rk2"}
    a3:
      stay: {a3: "1 - rk3", d3: "rk3"}
      cw: {a0: "1 - rk3", d3: "rk3"}
      ccw: {a2: "1 - rk3", d3: "rk3"}
    d0: {stay: {d0: 1}}
    d1: {stay: {d1: 1}}
    d2: {stay: {d2: 1}}
    d3: {stay: {d3: 1}}
reward: "rho*(mu[a0] + mu[a1] + mu[a2] + mu[a3]) - (1 - rho)*(nu[a0] + nu[a1] + nu[a2] + nu[a3])"
solver:
  resolution: 10
