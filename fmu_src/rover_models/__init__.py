"""Pure maths of rover-cosim: kinematics, control law, trajectories.

No FMI, no I/O, no numpy: this package is bundled into every FMU (under a
build-specific name, see build_scripts/build_fmus.py) and imported by the master.
"""
