format: 1
name: rps
description: |
  Constrained rock-paper-scissors (MF-MAPPO, arXiv 2504.21164): value 1/3 in closed form.
  Each agent is a rock (R), paper (P) or scissors (S) and may only stay or move one step around
  the cycle R -> P -> S -> R, deterministically; the reward is mu^T A nu at the end, A the
  rock-paper-scissors matrix (A[x, y] = 1 when x beats y, -1 when y beats x, 0 on ties), so
  A^T = -A and every row and column of A sums to 0. Blue starts all rock, Red all scissors.

  Closed form (T = 1, the terminal reward only). Blue moves a fraction a of its rocks to
  paper, mu_1 = (1 - a, a, 0); Red a fraction b of its scissors to rock, nu_1 = (b, 0, 1 - b).
  Then r = (1 - a)(1 - b) + a(b - (1 - b)) = 1 - 2a - b + 3ab. The lower value is
  max_a min_b r = max_a min(1 - 2a, a) = 1/3 (at a = 1/3), the upper min_b max_a r =
  min_b max(1 - b, 2b - 1) = 1/3 (at b = 2/3): the value is 1/3, both teams' mean fields
  playing the roles of the mixed strategies of the bilinear game. The grid finds it exactly at
  a resolution divisible by 3: the targets (2/3, 1/3, 0) and (2/3, 0, 1/3) are grid points on
  the edges the sets lie on, where the interpolation is linear and the reward is linear in
  each team's mean field.

  From the uniform pair (--mu0 R=1/3,P=1/3,S=1/3 --nu0 the same) the value is 0 by the cyclic
  symmetry: a uniform team stays uniform when all its agents stay, and 1^T A = 0 = A 1 makes
  every reward 0 whatever the other team does, so lower >= 0 >= upper.
horizon: 1
rho: 0.5
blue:
  states: [R, P, S]
  actions: [stay, move]
  initial: {R: 1}
  kernel:
    R: {stay: {R: 1}, move: {P: 1}}
    P: {stay: {P: 1}, move: {S: 1}}
    S: {stay: {S: 1}, move: {R: 1}}
red:
  states: [R, P, S]
  actions: [stay, move]
  initial: {S: 1}
  kernel:
    R: {stay: {R: 1}, move: {P: 1}}
    P: {stay: {P: 1}, move: {S: 1}}
    S: {stay: {S: 1}, move: {R: 1}}
reward:
  default: 0
  1: "mu[R]*(nu[S] - nu[P]) + mu[P]*(nu[R] - nu[S]) + mu[S]*(nu[P] - nu[R])"
solver:
  resolution: 30
