name: two_by_two_coupled
description: >-
  Benchmark (issue 18): each team of two 2-state sub-populations (A 40%, B 60%) with 3 actions, kernels mixing two fixed rows with weights depending on both teams' mean fields, a bilinear terminal reward; a 4-dimensional pair grid like a 3-state game's. Random numbers, fixed seed.
horizon: 2
rho: 0.5
define:
  wbA: "0.5*(nu[ya1] + mu[xb2])"
  wbB: "0.5*(nu[yb1] + mu[xa1])"
  wrA: "0.5*(mu[xa1] + nu[yb2])"
  wrB: "0.5*(mu[xb1] + nu[ya2])"
blue:
  populations:
    A:
      share: 0.4
      states: [xa1, xa2]
      actions: [u1, u2, u3]
      initial: {xa1: 0.5, xa2: 0.5}
      kernel:
        xa1:
          u1: {xa1: "0.5217 + (0.5234 - 0.5217)*wbA", xa2: "0.4783 + (0.4766 - 0.4783)*wbA"}
          u2: {xa1: "0.4954 + (0.3200 - 0.4954)*wbA", xa2: "0.5046 + (0.6800 - 0.5046)*wbA"}
          u3: {xa1: "0.2068 + (0.3260 - 0.2068)*wbA", xa2: "0.7932 + (0.6740 - 0.7932)*wbA"}
        xa2:
          u1: {xa1: "0.9358 + (0.3599 - 0.9358)*wbA", xa2: "0.0642 + (0.6401 - 0.0642)*wbA"}
          u2: {xa1: "0.8432 + (0.8412 - 0.8432)*wbA", xa2: "0.1568 + (0.1588 - 0.1568)*wbA"}
          u3: {xa1: "0.4148 + (0.2211 - 0.4148)*wbA", xa2: "0.5852 + (0.7789 - 0.5852)*wbA"}
    B:
      share: 0.6
      states: [xb1, xb2]
      actions: [u1, u2, u3]
      initial: {xb1: 0.5, xb2: 0.5}
      kernel:
        xb1:
          u1: {xb1: "0.7238 + (0.4951 - 0.7238)*wbB", xb2: "0.2762 + (0.5049 - 0.2762)*wbB"}
          u2: {xb1: "0.3511 + (0.5763 - 0.3511)*wbB", xb2: "0.6489 + (0.4237 - 0.6489)*wbB"}
          u3: {xb1: "0.5008 + (0.5001 - 0.5008)*wbB", xb2: "0.4992 + (0.4999 - 0.4992)*wbB"}
        xb2:
          u1: {xb1: "0.4905 + (0.5606 - 0.4905)*wbB", xb2: "0.5095 + (0.4394 - 0.5095)*wbB"}
          u2: {xb1: "0.5842 + (0.5291 - 0.5842)*wbB", xb2: "0.4158 + (0.4709 - 0.4158)*wbB"}
          u3: {xb1: "0.1873 + (0.3808 - 0.1873)*wbB", xb2: "0.8127 + (0.6192 - 0.8127)*wbB"}
red:
  populations:
    A:
      share: 0.4
      states: [ya1, ya2]
      actions: [v1, v2, v3]
      initial: {ya1: 0.5, ya2: 0.5}
      kernel:
        ya1:
          v1: {ya1: "0.4205 + (0.4737 - 0.4205)*wrA", ya2: "0.5795 + (0.5263 - 0.5795)*wrA"}
          v2: {ya1: "0.5399 + (0.8888 - 0.5399)*wrA", ya2: "0.4601 + (0.1112 - 0.4601)*wrA"}
          v3: {ya1: "0.4091 + (0.5946 - 0.4091)*wrA", ya2: "0.5909 + (0.4054 - 0.5909)*wrA"}
        ya2:
          v1: {ya1: "0.5138 + (0.0873 - 0.5138)*wrA", ya2: "0.4862 + (0.9127 - 0.4862)*wrA"}
          v2: {ya1: "0.4046 + (0.5238 - 0.4046)*wrA", ya2: "0.5954 + (0.4762 - 0.5954)*wrA"}
          v3: {ya1: "0.4954 + (0.7005 - 0.4954)*wrA", ya2: "0.5046 + (0.2995 - 0.5046)*wrA"}
    B:
      share: 0.6
      states: [yb1, yb2]
      actions: [v1, v2, v3]
      initial: {yb1: 0.5, yb2: 0.5}
      kernel:
        yb1:
          v1: {yb1: "0.9339 + (0.5972 - 0.9339)*wrB", yb2: "0.0661 + (0.4028 - 0.0661)*wrB"}
          v2: {yb1: "0.6442 + (0.8524 - 0.6442)*wrB", yb2: "0.3558 + (0.1476 - 0.3558)*wrB"}
          v3: {yb1: "0.6220 + (0.1585 - 0.6220)*wrB", yb2: "0.3780 + (0.8415 - 0.3780)*wrB"}
        yb2:
          v1: {yb1: "0.4411 + (0.6231 - 0.4411)*wrB", yb2: "0.5589 + (0.3769 - 0.5589)*wrB"}
          v2: {yb1: "0.4856 + (0.4058 - 0.4856)*wrB", yb2: "0.5144 + (0.5942 - 0.5144)*wrB"}
          v3: {yb1: "0.4489 + (0.7325 - 0.4489)*wrB", yb2: "0.5511 + (0.2675 - 0.5511)*wrB"}
reward:
  default: "0"
  2: "(-0.432)*0.16*mu[xa1]*nu[ya1] + (-1.13)*0.16*mu[xa1]*nu[ya2] + (0.674)*0.24*mu[xa1]*nu[yb1] + (-1.108)*0.24*mu[xa1]*nu[yb2] + (2.014)*0.16*mu[xa2]*nu[ya1] + (0.924)*0.16*mu[xa2]*nu[ya2] + (-0.359)*0.24*mu[xa2]*nu[yb1] + (0.571)*0.24*mu[xa2]*nu[yb2] + (1.612)*0.24*mu[xb1]*nu[ya1] + (2.834)*0.24*mu[xb1]*nu[ya2] + (-0.923)*0.36*mu[xb1]*nu[yb1] + (1.065)*0.36*mu[xb1]*nu[yb2] + (0.518)*0.24*mu[xb2]*nu[ya1] + (-0.28)*0.24*mu[xb2]*nu[ya2] + (1.092)*0.36*mu[xb2]*nu[yb1] + (0.507)*0.36*mu[xb2]*nu[yb2]"
solver:
  resolution: 20
