"""rawmpc_lit: Risk-aware World Model Predictive Control on highway-env."""

__version__ = "0.2.0"
