"""hydrobs.report"""
