"""Solvers: the factor graph, batch Levenberg-Marquardt, iSAM2 replanning, attempts."""
