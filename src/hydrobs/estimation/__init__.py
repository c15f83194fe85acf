"""hydrobs.estimation"""
