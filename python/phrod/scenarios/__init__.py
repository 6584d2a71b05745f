"""What a user runs: one closed-loop run (``closed_loop``), the setpoint and spiral scans
(``scan``), the reference shaping they use (``feedforward``), the resonant scan
(``resonant``), the comparison of every scanning variant (``comparison``) and the simulated rig
(``rig``)."""
