"""hydrobs.actuators"""
