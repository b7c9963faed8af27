"""knee_ocp.muscles"""
