"""hydrobs.scenarios"""
