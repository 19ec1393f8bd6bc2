"""Reference MPC problem and the peer solvers the firmware is compared with (SPEC §10).

- `mpc_problem`: numpy reference of the cost of docs/mpc_cost.md (parameters, A_d/B_d,
  rollout, cost, analytic gradient and Hessian, LQR feedback-rollout start).
- `seed_mpc`: the seed thesis' NNO/NGD with central differences (the runtime baseline).
- `ipopt_mpc`: CasADi + IPOPT on the identical cost (imports casadi lazily).
"""
