"""hydrobs.control"""
