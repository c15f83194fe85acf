"""hydrobs.viz"""
