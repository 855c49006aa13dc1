"""ecoat's fidelity report (``ecoat-report`` / ``python -m ecoat_report``):
every representation against the coating model, through ``ecoat lookup
--binary``."""
