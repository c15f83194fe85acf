"""hydrobs.plants"""
