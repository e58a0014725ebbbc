"""LightningModules and data modules."""
