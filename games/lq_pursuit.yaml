# A pursuit in the plane (linear-quadratic teams, docs/game-format.md, "Extension:
# linear-quadratic teams"). Each agent is a point in R^2 that steers its velocity (a damped
# single integrator). Blue's swarm pursues Red's: Blue is rewarded for a small distance between
# the teams' centres (mean_reward = -w |xbar - ybar|^2), Red for a large one, but Red's reward for
# distance is weaker than Blue's penalty in the mean game's stage, so the game has a saddle point.
# Each team also keeps its own agents together (state_cost on deviations and on the mean) and
# pays for control.
name: lq_pursuit
description: "Blue's swarm chases Red's swarm in the plane; both keep formation."
horizon: 30
discount: 0.98
rho: 0.5
linear_quadratic:
  blue:
    A: [[0.98, 0.0], [0.0, 0.98]]
    B: [[0.5, 0.0], [0.0, 0.5]]
    noise: [[0.01, 0.0], [0.0, 0.01]]
    initial: {mean: [0.0, 0.0], covariance: [[0.3, 0.0], [0.0, 0.3]]}
    state_cost: [[0.05, 0.0], [0.0, 0.05]]
    control_cost: [[1.0, 0.0], [0.0, 1.0]]
  red:
    A: [[0.98, 0.0], [0.0, 0.98]]
    B: [[0.3, 0.0], [0.0, 0.3]]
    noise: [[0.02, 0.0], [0.0, 0.02]]
    initial: {mean: [3.0, 1.0], covariance: [[0.2, 0.05], [0.05, 0.2]]}
    state_cost: [[0.05, 0.0], [0.0, 0.05]]
    control_cost: [[1.5, 0.0], [0.0, 1.5]]
  # m = (xbar_1, xbar_2, ybar_1, ybar_2): -|xbar - ybar|^2
  mean_reward:
    - [-1.0, 0.0, 1.0, 0.0]
    - [0.0, -1.0, 0.0, 1.0]
    - [1.0, 0.0, -1.0, 0.0]
    - [0.0, 1.0, 0.0, -1.0]
  terminal_mean_reward:
    - [-5.0, 0.0, 5.0, 0.0]
    - [0.0, -5.0, 0.0, 5.0]
    - [5.0, 0.0, -5.0, 0.0]
    - [0.0, 5.0, 0.0, -5.0]
