"""knee_ocp.model"""
