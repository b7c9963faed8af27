"""knee_ocp.analysis"""
