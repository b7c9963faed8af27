"""knee_ocp.io"""
