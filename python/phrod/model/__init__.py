"""The rod models: statics by shooting (``statics``), the port-Hamiltonian rod (``phs_rod``)
and the classic Cosserat dynamics (``cosserat_dynamics``), with their common release result
(``results``). Thin orchestration of the C++ core."""
