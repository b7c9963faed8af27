"""knee_ocp.solvers"""
