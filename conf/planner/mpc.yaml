# Chance-constrained latent MPC (dissertation §3.3.3 eq. 3.11-3.15, §3.4.6). Schema: tactrl.planning.MPCParams.
#   planner.mode=exact                 the dissertation's NLP (Σ as decision variables, IPOPT)
#   planner.receding=plan              send the whole plan, re-plan after N steps (§3.4.6's choice)
#   planner.jit=true                   compile to C once (cached under $TACTRL_CACHE or ~/.cache/tactrl)
defaults:
  - mpc_schema
  - _self_

horizon: 25                 # §3.4.6: 25 datapoints
mode: fast                  # fast: zero-order covariances along the shifted plan (Lahr et al. 2023); exact: eq. 3.15
receding: first             # first: apply u_0, re-plan every 0.2 s step; plan: the whole plan (§3.4.6)
p_u: 0.95                   # Pr(u in U) >= p_u per step (eq. 3.1d); §3.3.3 gives no value
state_weight: [1.0]         # diag Q of eq. 3.13 (one value: every latent dim)
terminal_weight: 1.0        # l_f of eq. 3.1a as a multiple of Q (0: eq. 3.15's sum to N-1)
control_weight: [0.0]       # diag R on u/u_max; eq. 3.13 has no control cost
feedback_gain: null         # K of eq. 3.11, [n_u][n_x] m/s per latent unit; null: 0 (§3.3.3: chosen heuristically).
                            # With K = 0 the eq. 3.14 back-off c*sqrt(K Σ Kᵀ) is 0: the chance constraints are the plain
                            # box. Give a K (tools/bench/mpc.py uses [[-0.01, 0], [0, -0.01]]) for them to tighten; a
                            # learned latent's axes need not align with the controls, so no K is a safe default.
max_speed_m_per_s: 0.05     # = env.world.max_speed_m_per_s; the box |u_j| <= 0.05/sqrt(2) lies inside the speed disc
sigma0: zero                # Σ_0 of eq. 3.15 (zero), or the encoder's covariance (filter)
max_failures: 3             # consecutive failed solves before the safe stop (zero velocity)
solver: null                # rti | sqp | ipopt; null: fast -> rti (one Gauss-Newton SQP step per control step), exact -> ipopt
hessian: null               # null: fast -> gauss-newton, exact -> exact
max_iter: null              # null: fast 1, exact 100
cold_iter: 30               # SQP iterations of an episode's first (cold) solve
tol: 1.0e-06
qpsol: qrqp
jit: false
jit_flags: [-O1]
cache_dir: null
goal_var_ratio: 0.5         # flag a goal where the GP's latent variance exceeds half its prior variance
