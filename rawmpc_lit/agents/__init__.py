"""Everything that drives: the collecting agent, RaWMPC, and (later) the baselines."""
