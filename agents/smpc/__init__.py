"""Stochastic MPC parts: the EV prediction model, constraint generation, the QP, the TV filter."""
