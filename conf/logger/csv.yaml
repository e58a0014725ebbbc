# CSV logs in the run directory (the default).
_target_: lightning.pytorch.loggers.CSVLogger
name: logs
