"""The pythonfmu slave scripts, one FMU each (see build_scripts/build_fmus.py)."""
