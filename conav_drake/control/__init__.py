"""Safety layer and model-based baseline: OSQP safety filter, safety stop, CasADi MPC (no pydrake)."""
